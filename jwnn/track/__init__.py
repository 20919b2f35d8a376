"""The DRASiW tracker: config (and its parts), pure init/step, policies, the driver (host loop or the
compiled rollout) and a whole-clip runner."""
from jwnn.track.config import TrackerConfig
from jwnn.track.parts import Encoder, Mask, Recovery, Retina, Search, Single, TwoClass
from jwnn.track.tracking import TrackResult, summarize, track, track_batch
from jwnn.track.tracker import DRASiWTracker, StepOutput, TrackerState, build, make_tracker, start

__all__ = ["TrackerConfig", "Retina", "Encoder", "TwoClass", "Single", "Search", "Recovery", "Mask", "TrackResult",
           "track", "track_batch", "summarize", "DRASiWTracker", "StepOutput", "TrackerState", "build", "make_tracker",
           "start"]
