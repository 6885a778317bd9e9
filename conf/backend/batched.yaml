# Batched CM backend: padded PyTorch tensors warped stage by stage (the paper's batched baseline).
# Built by evdepth.components.build_backend: instantiate(_target_, name, motion=loss.motion).
_target_: evdepth.backends.get_backend
name: batched
