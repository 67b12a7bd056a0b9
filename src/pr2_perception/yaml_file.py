"""Reading a YAML file with one clear error (naming the file) for an unreadable file or invalid YAML."""
import yaml


def read_yaml(path, error=ValueError, what="YAML file"):
    """yaml.safe_load of the file; OSError and YAMLError become `error` with a message naming `what` and `path`."""
    try:
        with open(path) as f:
            return yaml.safe_load(f)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise error(f"{what} {path} is not valid YAML: {exc}") from None
