"""``ompp data``: an archive fetched through a local ``file://`` address (no network), checked
and unpacked where ``ompp eval NAME`` finds it; offline, a damaged or a foreign archive
gives one line and unpacks nothing."""

import hashlib
import pickle
import zipfile

import pytest

from ompp.cli import main
from ompp.common.errors import OmppInputError
from ompp.evaluation.downloads import ARCHIVES, download, locate
from tests.test_tapvid_pickle import entry


def davis_zip(path, videos=1):
    data = pickle.dumps({f"clip{k}": entry(k) for k in range(videos)})
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("tapvid_davis/tapvid_davis.pkl", data)
        z.writestr("tapvid_davis/README.md", "test archive\n")
    return path


def test_a_file_url_downloads_checks_and_unpacks_where_eval_looks(tmp_path, monkeypatch, capsys):
    z = davis_zip(tmp_path / "tapvid_davis.zip", videos=2)
    sha = hashlib.sha256(z.read_bytes()).hexdigest()
    monkeypatch.setenv("OMPP_DATA", str(tmp_path / "data"))
    rc = main(["data", "tapvid-davis", "--url", z.as_uri(), "--sha256", sha])
    assert rc == 0, capsys.readouterr().err
    target = tmp_path / "data" / "tapvid_davis" / "tapvid_davis.pkl"
    assert target.is_file() and locate("tapvid-davis") == target
    assert sha in (target.parent / "SHA256SUMS").read_text()
    assert not list((tmp_path / "data").glob(".*part"))
    rc = main(["eval", "tapvid-davis", "--preset", "tiny", "--iterations", "10",
               "--tapvid-size", "48", "--work", str(tmp_path / "w"), "--no-baseline"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "TAP-Vid pickle, 2 videos" in out.out and "clip1" in out.out


def test_no_network_says_what_to_download_and_where_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("OMPP_DATA", str(tmp_path / "data"))
    rc = main(["data", "tapvid-davis", "--url", (tmp_path / "absent.zip").as_uri()])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert ARCHIVES["tapvid-davis"].url in err[0] and str(tmp_path / "data") in err[0]
    assert not (tmp_path / "data" / "tapvid_davis").exists()


def test_eval_of_a_name_not_fetched_says_how_to_fetch_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("OMPP_DATA", str(tmp_path / "empty"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    rc = main(["eval", "tapvid-davis", "--work", str(tmp_path / "w")])
    err = capsys.readouterr().err
    assert rc == 2 and "`ompp data tapvid-davis` fetches it" in err


def test_a_wrong_checksum_unpacks_nothing(tmp_path):
    z = davis_zip(tmp_path / "a.zip")
    with pytest.raises(OmppInputError, match="SHA-256 .* expected 00"):
        download("tapvid-davis", tmp_path / "data", url=z.as_uri(), sha256="00" * 32)
    assert not (tmp_path / "data" / "tapvid_davis").exists()


def test_a_truncated_archive_is_refused(tmp_path):
    z = davis_zip(tmp_path / "a.zip")
    cut = tmp_path / "cut.zip"
    cut.write_bytes(z.read_bytes()[: z.stat().st_size // 2])
    with pytest.raises(OmppInputError, match="not a zip archive"):
        download("tapvid-davis", tmp_path / "data", url=cut.as_uri())
    assert not (tmp_path / "data" / "tapvid_davis").exists()


def test_an_archive_without_the_expected_file_is_refused(tmp_path):
    z = tmp_path / "other.zip"
    with zipfile.ZipFile(z, "w") as f:
        f.writestr("something/else.txt", "x")
    with pytest.raises(OmppInputError, match="lacks .*tapvid_davis.pkl"):
        download("tapvid-davis", tmp_path / "data", url=z.as_uri())


def test_a_member_that_would_unpack_outside_the_folder_is_refused(tmp_path):
    z = tmp_path / "evil.zip"
    with zipfile.ZipFile(z, "w") as f:
        f.writestr("tapvid_davis/tapvid_davis.pkl", "x")
        f.writestr("../outside.txt", "x")
    with pytest.raises(OmppInputError, match="outside"):
        download("tapvid-davis", tmp_path / "data", url=z.as_uri())
    assert not (tmp_path / "outside.txt").exists()
