# SafeCast (small): no temporal encoder, one merged uncertainty-aware GAT (paper, "SafeCast
# (small)"). An overlay for any dataset config:
#   safecast fit --config experiments/ngsim.yaml --config experiments/small.yaml
model:
  net:
    class_path: safecast.models.safecast.SafeCast
    init_args:
      config: {variant: small}
