"""FMU files checked before anything runs: a zip with safe entry paths, a valid model
description, co-simulation or model exchange, a binary for this platform; extracted to a
private folder."""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from ..cache import sha256_file, valid_fmus_dir
from ..errors import FmuLoadError


@dataclass
class FmuFile:
    """An FMU that passed the pre-run checks, extracted to a private folder.

    Attributes
    ----------
    path
        The ``.fmu`` file.
    sha256
        Its hash, for the log's metadata.
    model_description
        FMPy's parsed model description.
    unzip_dir
        Where it was extracted (removed by :meth:`close`).
    fmi_version
        2 or 3.
    """

    path: Path
    sha256: str
    model_description: Any
    unzip_dir: Path
    fmi_version: int

    @property
    def interfaces(self) -> tuple[str, ...]:
        """What the FMU offers and the master runs: ``"co_simulation"``, ``"model_exchange"``, or both."""
        md = self.model_description
        return tuple(name for name, part in _RUNNABLE if getattr(md, part) is not None)

    def interface_info(self, interface: str):
        """FMPy's ``CoSimulation`` or ``ModelExchange`` element of the model description."""
        return getattr(self.model_description, dict(_RUNNABLE)[interface])

    def default_interface(self) -> str:
        """Co-simulation where offered (the FMU's own solver), else model exchange."""
        return self.interfaces[0]

    @property
    def identifier(self) -> str:
        """The model identifier of the default interface."""
        return self.identifier_for(self.default_interface())

    def identifier_for(self, interface: str) -> str:
        """The model identifier (the library's name) of an interface."""
        return self.interface_info(interface).modelIdentifier

    @property
    def variables(self) -> dict[str, Any]:
        """Model variables by name."""
        return {v.name: v for v in self.model_description.modelVariables}

    def close(self) -> None:
        """Remove the extracted files."""
        shutil.rmtree(self.unzip_dir, ignore_errors=True)


# The interfaces the master runs, in order of preference, with FMPy's attribute for each.
_RUNNABLE = (("co_simulation", "coSimulation"), ("model_exchange", "modelExchange"))


def binary_platform(fmi_version: int) -> str:
    """The ``binaries/`` folder name for this machine."""
    import fmpy

    return fmpy.platform if fmi_version == 2 else fmpy.platform_tuple


# The most an FMU may extract to (bytes; COSIM_FMU_MAX_BYTES overrides): a plant with large
# resources stays well under it, a zip bomb (a small archive that inflates to gigabytes) does not.
DEFAULT_MAX_EXTRACTED = 1 << 30


def max_extracted_bytes() -> int:
    """The extraction cap in bytes: ``$COSIM_FMU_MAX_BYTES`` or :data:`DEFAULT_MAX_EXTRACTED`."""
    text = os.environ.get("COSIM_FMU_MAX_BYTES", "")
    try:
        return int(text) if text else DEFAULT_MAX_EXTRACTED
    except ValueError:
        raise FmuLoadError(f"COSIM_FMU_MAX_BYTES must be a whole number of bytes, got {text!r}") from None


def _safe_members(zf: zipfile.ZipFile, path: Path) -> list[zipfile.ZipInfo]:
    members = zf.infolist()
    total, cap = sum(info.file_size for info in members), max_extracted_bytes()
    if total > cap:
        raise FmuLoadError(
            f"{path}: the archive would extract to {total / 2**20:.1f} MiB, over the {cap / 2**20:.0f} MiB "
            "cap; refusing to extract it (set COSIM_FMU_MAX_BYTES to allow a larger FMU)"
        )
    for info in members:
        name = info.filename
        parts = PurePosixPath(name).parts
        if name.startswith(("/", "\\")) or "\\" in name or ":" in name or ".." in parts:
            raise FmuLoadError(
                f"{path}: zip entry '{name}' would be extracted outside the "
                "extraction folder; refusing to extract this FMU"
            )
    return members


def open_fmu(path: Path | str) -> FmuFile:
    """Check and extract an FMU.

    FMPy validates the model description against the FMI schemas once per FMU
    content (and FMPy version): the verdict is kept in the cache
    (:func:`cosim.cache.valid_fmus_dir`), since loading the schemas costs more
    than the rest of opening a small FMU.

    Parameters
    ----------
    path
        The ``.fmu`` file.

    Returns
    -------
    FmuFile

    Raises
    ------
    FmuLoadError
        For a missing file, a file that is not a zip, an unsafe entry path, a
        missing or invalid model description, an FMU that offers neither
        co-simulation nor model exchange (FMI 2.0/3.0), or one without a
        binary for this platform.
    """
    from fmpy import read_model_description

    path = Path(path)
    if not path.exists():
        raise FmuLoadError(f"FMU not found: {path}")
    if not path.is_file() or not zipfile.is_zipfile(path):
        raise FmuLoadError(f"{path} is not an FMU: it is not a zip archive")
    remove_stale_extractions()
    unzip_dir = Path(tempfile.mkdtemp(prefix=f"{EXTRACTION_PREFIX}{os.getpid()}-{path.stem}-"))
    try:
        with zipfile.ZipFile(path) as zf:
            members = _safe_members(zf, path)
            if "modelDescription.xml" not in zf.namelist():
                raise FmuLoadError(f"{path}: the archive has no modelDescription.xml")
            zf.extractall(unzip_dir, members)
        digest = sha256_file(path)
        verdict = _validation_verdict(digest)
        validate = not verdict.exists()  # these bytes passed before: the schemas need not load again (18 ms)
        try:
            md = read_model_description(str(unzip_dir), validate=validate)
        except Exception as exc:  # FMPy raises several types for a bad XML
            raise FmuLoadError(f"{path}: invalid modelDescription.xml: {exc}") from exc
        if validate:
            _note_valid(verdict)
        version = {"2.0": 2}.get(md.fmiVersion, 3 if str(md.fmiVersion).startswith("3.") else 0)
        if not version:
            raise FmuLoadError(f"{path}: FMI version {md.fmiVersion} is not supported (2.0 or 3.0)")
        file = FmuFile(path, digest, md, unzip_dir, version)
        if not file.interfaces:
            raise FmuLoadError(
                f"{path}: neither co-simulation nor model exchange ({_interfaces(md)}); the master runs "
                "those two (Scheduled Execution needs a scheduler the master does not have)"
            )
        for identifier in sorted({file.identifier_for(i) for i in file.interfaces}):
            _check_binary(path, unzip_dir, version, identifier)
        return file
    except BaseException:
        shutil.rmtree(unzip_dir, ignore_errors=True)
        raise


def _validation_verdict(digest: str) -> Path:
    """The file whose presence says that the FMU of this content hash passed FMPy's validation of
    its model description (and build description) under this FMPy version."""
    from fmpy import __version__

    return valid_fmus_dir() / f"{digest}-fmpy-{__version__}"


def _note_valid(verdict: Path) -> None:
    """Note a passed validation; a cache that cannot be written only means validating again."""
    try:
        verdict.parent.mkdir(parents=True, exist_ok=True)
        verdict.touch()
    except OSError:
        pass


EXTRACTION_PREFIX = "cosim-fmu-"  # then the extracting process's id: a folder whose process is gone is stale
_SWEPT = False


def remove_stale_extractions() -> int:
    """Remove extraction folders left by processes that are gone (killed with SIGKILL, a crash): once per
    process, before its first extraction. Returns how many were removed."""
    global _SWEPT
    if _SWEPT:
        return 0
    _SWEPT = True
    removed = 0
    for folder in Path(tempfile.gettempdir()).glob(f"{EXTRACTION_PREFIX}*-*"):
        pid = folder.name[len(EXTRACTION_PREFIX) :].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)) and folder.is_dir():
            shutil.rmtree(folder, ignore_errors=True)
            removed += 1
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def _interfaces(md) -> str:
    """The interfaces an FMU offers, for a message."""
    parts = (("scheduled execution", getattr(md, "scheduledExecution", None)),)
    offered = [name for name, part in parts if part is not None]
    return " and ".join(offered) + " only" if offered else "no interface declared"


def _check_binary(path: Path, unzip_dir: Path, version: int, identifier: str) -> None:
    import fmpy

    platform = binary_platform(version)
    library = unzip_dir / "binaries" / platform / (identifier + fmpy.sharedLibraryExtension)
    if library.is_file():
        return
    present = sorted(p.name for p in (unzip_dir / "binaries").glob("*") if p.is_dir())
    have = ", ".join(present) if present else "none"
    raise FmuLoadError(
        f"{path}: no binary for this platform ({platform}/{library.name}); "
        f"the FMU has binaries for: {have}. Rebuild it from its sources for {platform}."
    )
