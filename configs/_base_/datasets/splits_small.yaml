# Splits at quickstart scale; the paper's are val 500, pool 2000, sizes 10..2000 (SplitConfig defaults).
splits:
  val_size: 40
  pool_size: 160
  train_sizes: [10, 50, 100, 160]
  seed: 0
