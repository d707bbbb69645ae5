# The paper's experiment scale (Section 6): 2,500 clean images -> val 500 + pool 2,000, nested sets 10..2,000.
_base_: quickstart.yaml
num_images: 2500
splits:
  _delete_: true
  val_size: 500
  pool_size: 2000
  train_sizes: [10, 100, 250, 500, 1000, 1500, 2000]
  seed: 0
