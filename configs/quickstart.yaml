# `amateur-drawings quickstart --config configs/quickstart.yaml` is the same as no --config: these are the
# defaults of amateur_drawings.quickstart.QuickstartConfig (a test keeps them equal).
_base_: [_base_/synthetic_data.yaml, _base_/splits_small.yaml]
gallery:
  num: 16
  columns: 4
  tile_size_px: 256
  seed: 0
