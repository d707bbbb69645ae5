# Your own uploads on a CPU, as written: a folder of images (every image file below input.images_dir; add
# --set input.coco_file=FILE for a COCO file with one box per figure, whose crops are then embedded), the CPU-sized
# stages of stream_cpu.yaml (a tiny trunk at 64 px trained 300 steps on the folder's own images: minutes on a CPU), and
# the clusters reviewed by you: the run stops after clustering for you to mark them in WORK_DIR/cluster/gallery.html,
# then goes on when run again. No truth file, no simulated reviewer.
#   amateur-drawings filter run configs/filter/uploads_cpu.yaml --set input.images_dir=UPLOADS work_dir=runs/curate
_base_: stream_cpu.yaml
input: {images_dir: uploads, coco_file: null, truth_file: null}
work_dir: runs/curate
cluster_review: {source: file}
