"""``skdroso predict``: the place and confidence of every image of a folder, or of one image."""

from pathlib import Path

from .._utils.images import IMAGE_EXTENSIONS, bgr_to_rgb, read_image
from ..datasets import load_traversal
from ..metrics import predict_with_confidence
from .common import CommandError, load_model, with_sequence
from .options import add_pattern, add_sequence_length, subparser


def _images_to_place(args):
    """The images of ``predict``'s argument and their names: a folder, or one image file."""
    path = Path(args.images)
    if path.is_file() and path.suffix.lower() in IMAGE_EXTENSIONS:
        if args.pattern is not None:
            raise CommandError("--pattern selects files of a folder; got one file.")
        # decoded once, in the RGB order of a folder's images
        return [bgr_to_rgb(read_image(path))], [path.name]
    return load_traversal(path, pattern=args.pattern)


def run_predict(args):
    model = with_sequence(load_model(args.model), args.sequence_length)
    images, names = _images_to_place(args)
    places, confidence = predict_with_confidence(model, images)
    for name, place, score in zip(names, places, confidence):
        print(f"{name}\t{place}\t{score:.6g}")
    return 0


def add_predict_parser(subparsers):
    """The ``predict`` command's parser."""
    predict = subparser(
        subparsers, "predict", "predict the place of every image of a folder, or of one image",
        "Load a model file and print one line per image of PATH (a folder, in "
        "route order, or one image file): file name, place (the position of the "
        "reference image it matches, as labelled by 'skdroso train') and "
        "confidence (the best decision score), separated by tabs. The model file "
        "holds its preprocessing: the images are resized and normalised as in "
        "training.",
        run_predict,
    )
    predict.add_argument(
        "--model", required=True, metavar="FILE", help="Model file to load."
    )
    add_pattern(predict)
    predict.add_argument(
        "images", metavar="PATH", help="Folder of images, or one image file, to place."
    )

    add_sequence_length(
        predict, what=": the folder is one traversal in route order (default: the "
        "stored length of a sequence model, else none)",
    )
