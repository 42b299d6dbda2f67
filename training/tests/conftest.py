import torch

# The machine has 2 cores; more threads only oversubscribe.
torch.set_num_threads(2)
