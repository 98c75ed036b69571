# Budget profile of `make ablation` / `make compare`: each cell (method × seed) trains 4 epochs
# on a fixed 12 000-sample subset of the training split and is tested on a fixed 16 000-sample
# subset of the test split (the subsets depend on data.seed only, so every cell sees the same
# samples), sized so that 8 methods × 3 seeds on the SUMO default take about an hour on 2 CPU
# cores. Use on top of a dataset config; PROFILE=full in make drops it (the dataset's own budget).
trainer:
  max_epochs: 4
model:
  pretrain_epochs: 1
  scheduler:
    init_args: {T_0: 4}   # cosine restarts every 4 epochs
data:
  init_args:
    max_samples:
      train: 12000
      val: 4000
      test: 16000
