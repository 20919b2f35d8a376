"""The DRASiW tracker: config, pure init/step, policies, the driver (host loop or whole-clip scan) and a
whole-clip runner."""
from jwnn.track.config import TrackerConfig
from jwnn.track.run import TrackResult, summarize, track, track_batch
from jwnn.track.tracker import DRASiWTracker, StepOutput, TrackerState, build, make_tracker, start

__all__ = ["TrackerConfig", "TrackResult", "track", "track_batch", "summarize", "DRASiWTracker", "StepOutput",
           "TrackerState", "build", "make_tracker", "start"]
