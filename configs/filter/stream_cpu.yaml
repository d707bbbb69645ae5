# CPU-scale run on a synthetic upload stream (amateur_drawings.synth.uploads), scored against its truth:
#   amateur-drawings filter stream runs/stream3k --num 3000 --seed 0
#   amateur-drawings filter run configs/filter/stream_cpu.yaml
# A tiny trunk at 64 px on the uploaders' box crops, SimCLR (NT-Xent, in-batch negatives; set embed.moco.enabled
# for the MoCo queue), trained on the one trainer (training/trainer.py). Augmentations include the re-upload
# nuisances: perspective, light (colour jitter), crop, blur and JPEG re-compression.
# The cluster decisions come from a simulated reviewer who sees exactly the gallery members (nearest, median,
# farthest of each cluster) and discards a cluster when most of them are out of domain by the truth file, or marks
# it mixed; then it decides the images of the image page (scores that contradict their cluster, mixed clusters).
# Near-duplicates: joined signals (file hash, tolerant pHash and ink pHash, verified ORB matches, box-crop and
# whole-image embeddings) decided by the rule calibrated with `amateur-drawings filter calibrate`
# (filtering/config.py: CALIBRATED_RULE); the kept copy by filtering/signals.py: copy_quality and ORB coverage.
input:
  images_dir: runs/stream3k
  coco_file: runs/stream3k/annotations.json   # the uploaders' boxes: embed box crops, as the paper does
  truth_file: runs/stream3k/truth.json
work_dir: runs/filter_stream3k
embed:
  model: {trunk: tiny, projection_hidden_dim: 256, projection_dim: 64}
  # Augmentations close to the re-photo nuisances (perspective, light, mild crop, JPEG) and no mirror (a mirrored
  # drawing is another drawing): SimCLR's strong crops/flips/grayscale left re-photos unrecognisable after 400 CPU
  # steps (4% of them had their original as nearest neighbour).
  augment: {resolution_px: 64, flip_prob: 0.0, min_crop_scale: 0.7, perspective_prob: 0.7, perspective_distortion: 0.15,
            color_jitter: [0.4, 0.4, 0.3, 0.05], grayscale_prob: 0.1, blur_prob: 0.3, jpeg_prob: 0.7,
            jpeg_quality: [40, 90]}
  moco: {enabled: false, queue_size: 2048, momentum: 0.99}
  # Trained on the stream's own box crops (no labels, as the paper's): 300 steps, about 5 CPU minutes at 1,000 uploads
  # (docs/results/curation.md#a-trained-embedding: out-of-domain recall 0.960 -> 0.992 on the seed-0 stream)
  steps: 300
  batch_size: 64
  # The crops trained on are held in memory (training's private memory grew by 37 KB an upload: 417 MB at 1,000
  # uploads, 738 MB at 10,000). 300 steps of 64 draw 19,200, so at most 20,000 of them (a fixed random subset) bound
  # it at any N; below 20,000 uploads nothing changes.
  max_train_images: 20000
  optimizer: adamw      # SGD at lr 0.1 moved the loss from 4.8 to 3.3 in 400 steps
  learning_rate: 0.002
  temperature: 0.1
  cache_long_side_px: 80
  checkpoint_every_steps: 25
  eval_every_steps: 100
  threads: 1
  num_workers: 1
# pool_grid 4: the tiny trunk's 4 x 4 x 128 last feature map unpooled (2048-d, as many as the paper's ResNet-50):
# with global pooling (pool_grid 1) 31% of the re-photos had their original as nearest neighbour, with 4 x 4 78%.
extract: {l2_normalize: true, pool_grid: 4, batch_size: 128, shard_size: 1024, threads: 1}
# More, smaller clusters than the paper's 100 for 1.7M: about 30 uploads each (k = N / 30), so that one cluster rarely mixes
# drawings with photos, and the 15 members the gallery shows stand for it.
cluster: {num_clusters: 100, images_per_cluster: 30, features: embedding_and_statistics, max_points_per_centroid: 256,
          neighbour_clusters: 3}
cluster_review: {source: simulated, simulated_mixed_share: 0.2}
image_review: {max_fraction: 0.15}
dedup: {method: signals, candidate_neighbours: 2}
review: {batch_size: 200, thumbnail_px: 128}
