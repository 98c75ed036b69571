# Quick profile for the main job (`make run`): the SUMO default with a subset of the
# training samples and 5 epochs, sized to finish in about 10 minutes on 2 CPU cores.
# Use on top of experiments/sumo.yaml: --config experiments/sumo.yaml --config experiments/quick.yaml
trainer:
  max_epochs: 5
model:
  pretrain_epochs: 1
  scheduler:
    init_args: {T_0: 5}   # cosine restarts every 5 epochs
data:
  init_args:
    max_samples:
      train: 48000
      val: 8000
