# CPU-scale detector for smoke runs and the training-size sweeps on this machine: ResNet-18 + FPN from random
# initialisation, small images. No weights file, so the trunk must train (freeze_trunk: false; a trunk frozen at
# random initialisation gives non-finite losses). BN in the trunk is then ordinary BatchNorm2d.
_base_: maskrcnn_r50_fpn_paper.yaml
backbone: resnet18
weights: null
backbone_weights: null
freeze_trunk: false
min_size: 128
max_size: 192
# Fewer proposals and sampled RoIs than COCO's defaults: small images with one or two figures.
rpn_pre_nms_top_n_train: 300
rpn_post_nms_top_n_train: 300
rpn_pre_nms_top_n_test: 150
rpn_post_nms_top_n_test: 150
box_batch_size_per_image: 64
