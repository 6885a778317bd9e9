# Kernel CM backend: one C++ (CPU) / CUDA op per call, built just in time on first use.
name: kernel
