"""A synthetic upload stream with ground truth, so the curation funnel can be scored.

The paper's raw collection was 1.7M uploads to the public demo: drawings, but also photographs, pages of text,
logos, faces, screenshots, printed cartoons, and the same drawing uploaded again and again (Amateur Drawing Dataset
section). This package writes such a collection at small scale:

- in-domain drawings: :func:`amateur_drawings.synth.generate_sample`, and optionally real children's drawings
  (the ``texture.png`` of each character folder under ``characters_dir``, e.g. the package's sample characters);
- out-of-domain images (:data:`OUT_OF_DOMAIN_KINDS`): photo-like textures, natural photos (sky, ground, gravel,
  grass, objects), pages of text, documents (forms, tables), logos, faces, printed cartoons (flat colours, clean
  outlines), UI screenshots, noise, plain colours and patterns (all drawn here with OpenCV);
- re-uploads of a drawing (:data:`DUPLICATE_TRANSFORMS`): the same bytes, JPEG re-compression, a resize, a
  rotation up to 10 degrees, other light, a crop up to 10%, a second photo of the sheet (perspective, light, crop,
  JPEG), a photo of a screen showing it (moire, perspective, glare, blur) and, off in the profiles' mixes, the
  file turned by 90, 180 or 270 degrees;
- a few unreadable files (truncated JPEGs), which every stage must report and skip.

The mix is a :class:`StreamMix` (:data:`PROFILES` names two: ``default`` and ``held_out``, another mix of kinds
and transforms for scoring a method on a stream it was not tuned on).

Layout: ``OUT/images/NNNNNN.jpg``, ``OUT/annotations.json`` (COCO: the box each uploader drew, as the demo asked
for one; the paper embeds these box crops) and ``OUT/truth.json`` (one record per file, see :func:`plan_stream`). The file
order is shuffled so duplicates are not neighbours. Deterministic per seed; an interrupted call resumes.

:mod:`amateur_drawings.synth.uploads.real_folder` writes another such folder, small and systematic: the shipped
real drawings, every copy of each and the out-of-domain kinds (``bench/bench_curator_view.py``).
"""

from amateur_drawings.synth.uploads.out_of_domain import OUT_OF_DOMAIN_KINDS
from amateur_drawings.synth.uploads.reupload import DUPLICATE_TRANSFORMS, RIGHT_ANGLE_TRANSFORMS, reupload
from amateur_drawings.synth.uploads.stream import (ANNOTATIONS_FILE, IMAGE_DIR, IN_DOMAIN_KINDS, KINDS, PROFILES,
                                                   TRUTH_FILE, StreamMix, character_textures, load_truth, plan_stream,
                                                   real_drawing, render_record, stream_mix, write_upload_stream)

__all__ = ["ANNOTATIONS_FILE", "DUPLICATE_TRANSFORMS", "IMAGE_DIR", "IN_DOMAIN_KINDS", "KINDS", "OUT_OF_DOMAIN_KINDS",
           "PROFILES", "RIGHT_ANGLE_TRANSFORMS", "TRUTH_FILE", "StreamMix", "character_textures", "load_truth", "plan_stream", "real_drawing",
           "render_record", "reupload", "stream_mix", "write_upload_stream"]
