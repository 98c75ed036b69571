# NGSIM US-101 / I-80 (10 Hz, feet on disk, metres inside), CS-LSTM windows at 5 Hz.
config: base.yaml
trainer.default_root_dir: outputs/ngsim
model.pretrain_epochs: 2
data:
  class_path: safecast.data.NGSIMDataModule
  init_args:
    # Raw trajectories-*.txt, CSV exports or CS-LSTM TrainSet/ValSet/TestSet.mat files
    # (directories or globs); replace with where your copy of NGSIM lives.
    paths: [/path/to/NGSIM/data]
    locations: [us-101, i-80]   # of a CSV export (which also holds two urban arterials)
    batch_size: 128
    seed: 42
    window:
      hist_len: 16
      fut_len: 25
      step: 2
      stride: 1   # every frame is a sample time, as CS-LSTM
