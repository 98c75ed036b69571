# Overlay: the CS-LSTM baseline (Deo & Trivedi 2018, published sizes) instead of SafeCast, on
# any dataset config: --config experiments/<dataset>.yaml --config experiments/cslstm.yaml
# Same LightningModule, losses (MSE pre-training, then NLL + maneuver CE, as CS-LSTM's own
# training), metrics and splits as SafeCast; its time base comes from model.model.
model:
  network: cslstm
