"""Names of the files in a training run folder, importable without torch (the window and the
experiment runner look at run folders without loading the training code)."""

TRAINING_STATE = "training_state.safetensors"
