# Kernel CM backend: one C++ (CPU) / CUDA op per call, built just in time on first use.
# Built by evdepth.components.build_backend: instantiate(_target_, name, motion=loss.motion).
_target_: evdepth.backends.get_backend
name: kernel
