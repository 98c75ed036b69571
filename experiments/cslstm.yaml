# Overlay: the CS-LSTM baseline (Deo & Trivedi 2018, published sizes) instead of SafeCast, on
# any dataset config: --config experiments/<dataset>.yaml --config experiments/cslstm.yaml
# Same LightningModule, losses (MSE pre-training, then NLL + maneuver CE, as CS-LSTM's own
# training), metrics and splits as SafeCast; its time base is linked from the data. After a
# config that sets SafeCast's own settings (small.yaml, a run's config.yaml), drop them first
# (both networks take a `config`): ... --model.net.init_args.config null --config cslstm.yaml
model:
  net:
    class_path: safecast.models.cslstm.CSLSTM
