# The paper's detector (Section "Figure Detection"): Mask R-CNN, ResNet-50 + FPN, COCO-pretrained, backbone frozen,
# a 2-class head (background, human figure). Validates as training.models.DetectorConfig.
#
# weights: torchvision's published COCO state dict (MaskRCNN_ResNet50_FPN_Weights.COCO_V1). Nothing is downloaded:
# put the file at this path (relative to where you run) yourself, e.g. from
# https://download.pytorch.org/models/maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth. The sha256 here is the 8-hex-digit
# prefix torchvision puts in the file name (what torch.hub's check_hash verifies); `sha256sum FILE` must start with it.
backbone: resnet50
weights:
  path: weights/maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth
  sha256: bf2d0c1e
backbone_weights: null
freeze_trunk: true
# mmdetection's (and torchvision's) defaults for Mask R-CNN R50-FPN.
min_size: 800
max_size: 1333
box_score_threshold: 0.05
box_detections_per_img: 100
