"""Atomic file writes: a temp file in the same folder, fsync, os.replace. Readers (and a crash) see the old file
or the new one, whole; on any error the temp file is removed and the old file is untouched."""
import os
import tempfile
from pathlib import Path


def atomic_write(path, write, mode=0o644):
    """write(binary file object) fills the file; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)  # mkstemp makes 0600; results are for other users and tools to read
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_bytes(path, data, mode=0o644):
    return atomic_write(path, lambda f: f.write(data), mode)


def atomic_write_text(path, text, mode=0o644):
    return atomic_write(path, lambda f: f.write(text.encode("utf-8")), mode)


def atomic_write_png(path, image):
    """A PIL image or an (H,W,3) uint8 array to PNG, atomically."""
    from PIL import Image  # imported here: only pictures need PIL
    if not isinstance(image, Image.Image):
        image = Image.fromarray(image)
    return atomic_write(path, lambda f: image.save(f, format="PNG"))
