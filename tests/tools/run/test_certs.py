"""``stereonav certs``: the CA, the certificates and the configs it writes."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from stereonav.common.security import certs
from stereonav.tools import cli


def _load(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _signed_by(cert: x509.Certificate, ca: x509.Certificate) -> bool:
    try:
        cert.verify_directly_issued_by(ca)
    except (InvalidSignature, ValueError, TypeError):
        return False
    return True


def _cn(cert: x509.Certificate) -> str:
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def test_writes_a_ca_and_one_certificate_per_service(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pki"
    assert cli.main(["certs", str(out), "--services", "camera,disparity,decide,router",
                     "--hosts", "robot.local,192.168.7.2", "--days", "30"]) == 0
    assert "stereonav camera --config" in capsys.readouterr().out
    ca = _load(out / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for name in ("camera", "disparity", "decide", "router"):
        cert = _load(out / f"{name}.pem")
        assert _cn(cert) == name
        assert _signed_by(cert, ca)
        assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert ExtendedKeyUsageOID.CLIENT_AUTH in eku and ExtendedKeyUsageOID.SERVER_AUTH in eku
        days = (cert.not_valid_after_utc - cert.not_valid_before_utc).days
        assert 29 <= days <= 30
        key_file = out / f"{name}.key"
        assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
        key = serialization.load_pem_private_key(key_file.read_bytes(), password=None)
        assert isinstance(key, ec.EllipticCurvePrivateKey)
        assert key.public_key().public_numbers() == cert.public_key().public_numbers()
    assert stat.S_IMODE((out / "ca.key").stat().st_mode) == 0o600
    assert not (out / "laptop.pem").exists()

    san = _load(out / "router.pem").extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["router", "robot.local"]
    assert [str(ip) for ip in san.get_values_for_type(x509.IPAddress)] == ["192.168.7.2"]
    camera_san = _load(out / "camera.pem").extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert camera_san.get_values_for_type(x509.DNSName) == ["camera"]


def test_configs_point_at_their_own_files(tmp_path: Path) -> None:
    out = tmp_path / "pki"
    assert cli.main(["certs", str(out), "--hosts", "robot.local,127.0.0.1"]) == 0
    for name in certs.DEFAULT_SERVICES:
        conf = zenoh.Config.from_file(str(out / f"{name}.json5"))
        tls = json.loads(conf.get_json("transport/link/tls"))
        assert tls["root_ca_certificate"] == str(out / "ca.pem")
        assert tls["connect_certificate"] == str(out / f"{name}.pem")
        assert tls["connect_private_key"] == str(out / f"{name}.key")
        assert tls["enable_mtls"] is True
        for path in (tls["root_ca_certificate"], tls["connect_certificate"]):
            assert Path(path).is_file()
        mode = json.loads(conf.get_json("mode"))
        assert mode == ("router" if name == "router" else "client")
        if name != "router":
            # the default router endpoint is the first --hosts entry
            assert json.loads(conf.get_json("connect/endpoints")) == ["tls/robot.local:7447"]
    router = zenoh.Config.from_file(str(out / "router.json5"))
    acl = json.loads(router.get_json("access_control"))
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects == {f"cn-{n}": [n]
                        for n in ("camera", "disparity", "decide", "drive", "laptop")}
    puts = {p["subjects"][0]: p["rules"][0] for p in acl["policies"] if "-puts-" in p["id"]}
    assert puts == {"cn-camera": "put-pair", "cn-disparity": "put-disparity",
                    "cn-decide": "put-direction", "cn-drive": "put-cmd_vel"}
    # tokens, queryables and replies: each service on its own keys, the laptop nowhere
    rules = {r["id"]: r for r in acl["rules"]}
    owned = {p["subjects"][0]: sorted(k for r in p["rules"] for k in rules[r]["key_exprs"])
             for p in acl["policies"] if p["id"].endswith("-own-keys")}
    assert owned == {f"cn-{n}": [f"stereonav/*/alive/{n}/**", f"stereonav/*/status/{n}/**",
                                 f"stereonav/*/status/{n}/**"]
                     for n in ("camera", "disparity", "decide", "drive")}
    assert rules["disparity-liveliness_token"]["messages"] == ["liveliness_token"]
    assert rules["disparity-reply"]["messages"] == ["reply"]
    common = rules["ingress-read"]
    assert not {"reply", "declare_queryable", "liveliness_token", "put"} & set(common["messages"])


def test_router_acl_knows_every_standard_identity(tmp_path: Path) -> None:
    # the laptop's identities are usually made later (--ca-dir): the router must know them
    out = tmp_path / "robot"
    assert cli.main(["certs", str(out), "--services", "router,camera,extra"]) == 0
    router = zenoh.Config.from_file(str(out / "router.json5"))
    acl = json.loads(router.get_json("access_control"))
    assert {s["cert_common_names"][0] for s in acl["subjects"]} == {
        "camera", "disparity", "decide", "drive", "laptop", "extra"}


def test_install_dir_is_where_the_configs_point(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pki"
    assert cli.main(["certs", str(out), "--install-dir", "/etc/stereonav/certs"]) == 0
    printed = capsys.readouterr().out
    bundle = out / "install"
    assert (f"Copy the 19 files in {bundle}/ (ca.pem and each service's .pem, .key, .json5; "
            f"not the CA's private key) to /etc/stereonav/certs/ on the target machine"
            in printed)
    assert f"scp {bundle}/* HOST:/etc/stereonav/certs/" in printed
    assert "stereonav router --config /etc/stereonav/certs/router.json5" in printed
    assert "stereonav decide --config /etc/stereonav/certs/decide.json5" in printed
    # the CA stays where it was made; what is copied holds its certificate, never its key
    assert {p.name for p in out.iterdir()} == {"ca.pem", "ca.key", "install"}
    assert {p.name for p in bundle.iterdir()} == {"ca.pem"} | {
        f"{n}{ext}" for n in certs.DEFAULT_SERVICES for ext in (".pem", ".key", ".json5")}
    assert (bundle / "ca.pem").read_bytes() == (out / "ca.pem").read_bytes()
    ca_key = (out / "ca.key").read_bytes()
    assert not any(ca_key in f.read_bytes() for f in bundle.iterdir())
    assert stat.S_IMODE((bundle / "camera.key").stat().st_mode) == 0o600
    # the same files as the shipped deploy/tls/ ones, apart from the connect endpoint
    for name in certs.DEFAULT_SERVICES:
        text = (bundle / f"{name}.json5").read_text()
        assert str(tmp_path) not in text
        assert text == certs.render_configs("/etc/stereonav/certs", connect=(
            "tls/localhost:7447",))[name]
    assert cli.main(["certs", str(tmp_path / "x"), "--install-dir", "relative/dir"]) == 2


def test_install_dir_with_ca_dir_ships_no_ca_key(tmp_path: Path) -> None:
    ca = tmp_path / "ca"
    assert cli.main(["certs", str(ca), "--services", "router"]) == 0
    out = tmp_path / "robot"
    assert cli.main(["certs", str(out), "--services", "camera,disparity", "--ca-dir", str(ca),
                     "--install-dir", "/etc/stereonav/certs"]) == 0
    assert sorted(p.name for p in (out / "install").iterdir()) == [
        "ca.pem", "camera.json5", "camera.key", "camera.pem", "disparity.json5",
        "disparity.key", "disparity.pem"]
    assert not list(out.rglob("ca.key"))


def test_ca_dir_adds_a_service_signed_by_the_existing_ca(tmp_path: Path) -> None:
    first = tmp_path / "pki"
    assert cli.main(["certs", str(first), "--services", "router,camera"]) == 0
    later = tmp_path / "later"
    assert cli.main(["certs", str(later), "--services", "decide", "--ca-dir", str(first)]) == 0
    assert _signed_by(_load(later / "decide.pem"), _load(first / "ca.pem"))
    assert not (later / "ca.key").exists()  # the CA key stays where it was
    assert (later / "ca.pem").read_bytes() == (first / "ca.pem").read_bytes()


@pytest.mark.parametrize(("args", "message"), [
    (["--services", ""], "no service names"),
    (["--services", "camera,camera"], "repeat"),
    (["--services", "bad name"], "bad service name"),
    (["--hosts", "not a host"], "bad host name"),
    (["--days", "0"], "--days must be >= 1"),
    (["--ca-dir", "/nonexistent/ca"], "cannot read the CA"),
    (["--install-dir", "etc/certs"], "absolute path"),
])
def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         args: list[str], message: str) -> None:
    assert cli.main(["certs", str(tmp_path / "pki"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_refuses_to_overwrite_without_force(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pki"
    assert cli.main(["certs", str(out), "--services", "camera"]) == 0
    before = (out / "camera.pem").read_bytes()
    assert cli.main(["certs", str(out), "--services", "camera"]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert (out / "camera.pem").read_bytes() == before
    assert cli.main(["certs", str(out), "--services", "camera", "--force"]) == 0
    assert (out / "camera.pem").read_bytes() != before


def test_output_path_that_is_a_file_is_bad_input(tmp_path: Path) -> None:
    path = tmp_path / "file"
    path.write_text("x")
    assert cli.main(["certs", str(path)]) == 2
