"""Re-export of `host.recording` (the recording format's home, below both
`trainer` and `hal_sim`); kept so `from trainer.recording import ...` works."""

from host.recording import *  # noqa: F401,F403
from host.recording import (COUNTER_MOD, FORMAT, FORMAT_VERSION, OPTIONAL_KEYS,  # noqa: F401
                            REQUIRED_KEYS, UNLABELLED, Recording, RecordingError, expand_paths,
                            load_recording, load_recordings, save_recording)
