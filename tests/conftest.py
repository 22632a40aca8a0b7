import torch as th

# SB3 is about 12x slower with 2 threads on 2-core machines.
th.set_num_threads(1)
