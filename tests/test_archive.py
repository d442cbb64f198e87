"""Safe extraction of FMU archives (plants/fmu/archive.py): crafted zips, caps, clean failure."""

from __future__ import annotations

import stat
import zipfile
from pathlib import Path

import pytest

from lbkan_fmu.errors import ConfigError
from plants.fmu.archive import ArchiveLimits, check_archive, extract_fmu


def make_zip(path: Path, members: dict[str, bytes], symlinks: dict[str, str] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
        for name, target in (symlinks or {}).items():
            info = zipfile.ZipInfo(name)
            info.create_system = 3
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, target)
    return path


def refused(path: Path, root: Path, match: str, limits: ArchiveLimits = ArchiveLimits()) -> str:
    with pytest.raises(ConfigError, match=match) as e:
        extract_fmu(path, limits)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg
    assert list(root.iterdir()) == [], "a refused archive must leave no temporary folder"
    return msg


def test_extracts_a_normal_archive(tmp_path, tmp_root):
    path = make_zip(tmp_path / "ok.fmu", {"modelDescription.xml": b"<x/>", "binaries/linux64/a.so": b"\0" * 10,
                                          "sources/": b"", "sources/a.c": b"int x;"})
    out = extract_fmu(path)
    assert out.parent == tmp_root
    assert (out / "modelDescription.xml").read_bytes() == b"<x/>"
    assert (out / "binaries/linux64/a.so").stat().st_size == 10
    assert (out / "sources").is_dir()
    assert len(check_archive(path)) == 4


def test_missing_file_and_not_a_zip(tmp_path, tmp_root):
    missing = tmp_path / "nope.fmu"
    msg = refused(missing, tmp_root, "does not exist")
    assert "nope.fmu" in msg
    text = tmp_path / "text.fmu"
    text.write_text("not a zip")
    refused(text, tmp_root, "not a zip")
    refused(tmp_path, tmp_root, "not a file")


@pytest.mark.parametrize("name, reason", [
    ("/etc/evil", "absolute path"),
    ("\\windows\\evil", "absolute path"),
    ("C:/evil.txt", "drive letter"),
    ("c:evil.txt", "drive letter"),
    ("../evil.txt", "'..' component"),
    ("binaries/../../evil.txt", "'..' component"),
    ("binaries\\..\\..\\evil.txt", "'..' component"),
])
def test_member_outside_the_folder(tmp_path, tmp_root, name, reason):
    # A good member first: nothing at all may be written before the bad one is seen.
    path = make_zip(tmp_path / "bad.fmu", {"modelDescription.xml": b"<x/>", name: b"owned"})
    msg = refused(path, tmp_root, reason)
    assert repr(name) in msg
    assert not (tmp_path / "evil.txt").exists()


def test_symlink_member(tmp_path, tmp_root):
    path = make_zip(tmp_path / "link.fmu", {"modelDescription.xml": b"<x/>"}, {"binaries/link": "/etc/passwd"})
    refused(path, tmp_root, "symbolic link")


def test_too_many_members(tmp_path, tmp_root):
    path = make_zip(tmp_path / "many.fmu", {f"f{i}.txt": b"x" for i in range(11)})
    msg = refused(path, tmp_root, "11 members", ArchiveLimits(max_members=10))
    assert "limit of 10" in msg
    assert extract_fmu(path, ArchiveLimits(max_members=11)).is_dir()


def test_too_large(tmp_path, tmp_root):
    path = make_zip(tmp_path / "bomb.fmu", {"a.bin": b"\0" * 5000, "b.bin": b"\0" * 5000})
    msg = refused(path, tmp_root, "10000 bytes", ArchiveLimits(max_total_bytes=9999))
    assert "limit of 9999" in msg


def test_member_lying_about_its_size(tmp_path, tmp_root):
    """A header that under-declares the size cannot smuggle more bytes past the cap."""
    path = make_zip(tmp_path / "liar.fmu", {"a.bin": b"\0" * 4000})
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("a.bin")
    # Patch the central directory's uncompressed size (offset 24 in the entry) down to 10 bytes.
    central = data.rfind(b"PK\x01\x02")
    data[central + 24:central + 28] = (10).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    assert info.file_size == 4000
    refused(path, tmp_root, "extraction failed|limit", ArchiveLimits(max_total_bytes=100))


def test_corrupt_member_cleans_up(tmp_path, tmp_root):
    path = make_zip(tmp_path / "crc.fmu", {"modelDescription.xml": b"<x/>", "z.bin": b"abc" * 1000})
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("z.bin")
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    data[start + 5] ^= 0xFF          # corrupt the deflate stream
    path.write_bytes(bytes(data))
    refused(path, tmp_root, "extraction failed")


@pytest.mark.parametrize("field, value", [("max_members", 0), ("max_total_bytes", -1), ("max_members", 1.5)])
def test_limits_are_checked(field, value):
    with pytest.raises(ConfigError, match=field):
        ArchiveLimits(**{field: value})
