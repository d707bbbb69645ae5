# `amateur-drawings quickstart --config configs/quickstart.yaml` is the same as no --config: these are the
# defaults of amateur_drawings.dataset_tools.quickstart.QuickstartConfig (a test keeps them equal).
_base_: [_base_/datasets/synthetic_data.yaml, _base_/datasets/splits_small.yaml]
gallery:
  num: 16
  columns: 4
  tile_size_px: 256
  seed: 0
chain:                       # after the data steps (skip with --data-only)
  sweep_config: configs/sweep/quickstart.yaml
  motion: zombie
  num_photos: 1                # validation photos animated through the exported ONNX models
  characters: [char1]          # real sample characters (amateur_drawings/sample_data/characters/...) animated from their folders
  max_frames: 100
