# Naive CM backend: a Python loop over events (the readable oracle; tiny inputs only).
# Built by evdepth.components.build_backend: instantiate(_target_, name, motion=loss.motion).
_target_: evdepth.backends.get_backend
name: naive
