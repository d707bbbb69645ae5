"""``amateur-drawings annotate``: correct boxes, masks and joints in the browser; convert to and from Label Studio
and CVAT.

    amateur-drawings annotate ANN.json --images DIR --out FIXED.json [--ids 3 7 9]
    amateur-drawings annotate CHAR_DIR
    amateur-drawings annotate ANN.json --export labelstudio --out tasks.json [--image-url-prefix /data/local-files/?d=]
    amateur-drawings annotate tasks.json --import labelstudio --out ANN.json
"""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "annotate",
        help="correct boxes, masks and joints in a browser editor (a COCO file or a character folder)",
        description="Open the correction editor on a COCO file with its images (corrections go to --out, the "
                    "source is never written) or on a character folder (corrected in place, originals kept in "
                    "annotate_backup/). With --export / --import, convert between COCO and Label Studio's JSON or "
                    "CVAT's XML (CVAT for images 1.1) instead.",
    )
    parser.add_argument("path", help="COCO annotation file (.json), character folder, or the file to --import")
    parser.add_argument("--images", metavar="DIR", help="the COCO file's images folder")
    parser.add_argument("--out", metavar="FILE", help="editor: corrected COCO file; --export/--import: the output")
    parser.add_argument("--ids", type=int, nargs="+", metavar="ID", help="edit only these image ids, in this order")
    parser.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default: any free one)")
    parser.add_argument("--no-browser", action="store_true", help="print the address instead of opening a browser")
    parser.add_argument("--export", choices=["labelstudio", "cvat"], help="convert the COCO file PATH to this format")
    parser.add_argument("--import", dest="import_format", choices=["labelstudio", "cvat"],
                        help="convert PATH from this format to a COCO file")
    parser.add_argument("--image-url-prefix", default="",
                        help="--export labelstudio: prefix of each task's image address (e.g. /data/local-files/?d=)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from amateur_drawings.annotate import AnnotateError

    if args.export and args.import_format:
        raise AnnotateError("annotate: give --export or --import, not both")
    if args.export or args.import_format:
        return _convert(args)
    return _edit(args)


def _convert(args: argparse.Namespace) -> int:
    from amateur_drawings.annotate import AnnotateError, cvat, labelstudio
    from amateur_drawings.coco import load_coco, save_coco

    if not args.out:
        raise AnnotateError("annotate --export/--import needs --out FILE")
    if args.export:
        dataset = load_coco(args.path)
        if args.export == "labelstudio":
            written = labelstudio.write_label_studio(dataset, args.out, image_url_prefix=args.image_url_prefix)
        else:
            written = cvat.write_cvat(dataset, args.out)
        print(json.dumps({"exported": str(written), "format": args.export, "images": len(dataset),
                          "annotations": dataset.num_annotations}))
        return 0
    reader = labelstudio.read_label_studio if args.import_format == "labelstudio" else cvat.read_cvat
    dataset = reader(args.path)
    save_coco(dataset, args.out)
    print(json.dumps({"imported": str(args.out), "format": args.import_format, "images": len(dataset),
                      "annotations": dataset.num_annotations}))
    return 0


def _edit(args: argparse.Namespace) -> int:
    import webbrowser

    from amateur_drawings.annotate import EditorServer, open_source

    source = open_source(args.path, args.images, args.out, args.ids)
    server = EditorServer(source, port=args.port)
    print(f"annotate: editing {server.title()} at {server.url}", flush=True)
    print("annotate: press Ctrl+C here to stop (every save is already on disk)", file=sys.stderr, flush=True)
    if not args.no_browser:
        webbrowser.open(server.url)
    try:
        server.serve_forever()
    finally:
        server.httpd.server_close()
    return 0
