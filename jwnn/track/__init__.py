"""The DRASiW tracker: config, pure init/step, policies, and a whole-clip runner."""
from jwnn.track.config import TrackerConfig
from jwnn.track.run import TrackResult, summarize, track
from jwnn.track.tracker import DRASiWTracker, StepOutput, TrackerState, build, make_tracker, start

__all__ = ["TrackerConfig", "TrackResult", "track", "summarize", "DRASiWTracker", "StepOutput",
           "TrackerState", "build", "make_tracker", "start"]
