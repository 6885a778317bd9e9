# Batched CM backend: padded PyTorch tensors warped stage by stage (the paper's batched baseline).
name: batched
