"""A small private PKI for stereonav, and the Zenoh configs that use it.

``create_pki`` writes a certificate authority and one certificate per service (the
certificate's common name is the service name, which the router's access control matches),
plus one ready Zenoh config per service that points at its own files, so that securing a
service is one flag: ``--config OUT_DIR/<service>.json5``.

Zenoh's TLS is rustls: it checks the router's certificate by its subjectAltName (never by
its common name), wants X.509 v3 with ``basicConstraints`` and accepts PKCS#8 keys, which is
what is written here. Needs the ``cryptography`` package (``pip install '.[security]'`` from
the clone).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import logging
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stereonav.common.security.errors import CertError

log = logging.getLogger(__name__)

#: the services of one robot, the router, and "laptop" (read-only tools: status, echo, view)
DEFAULT_SERVICES: tuple[str, ...] = ("router", "camera", "disparity", "decide", "drive",
                                     "laptop")
DEFAULT_HOSTS: tuple[str, ...] = ("localhost", "127.0.0.1")
DEFAULT_DAYS = 825
DEFAULT_ROUTER_LISTEN = "tls/0.0.0.0:7447"
DEFAULT_CONNECT = "tls/localhost:7447"

#: who may publish (put) where: the three data topics of every robot. The router enforces it.
PUBLISHERS: dict[str, str] = {"pair": "camera", "disparity": "disparity", "direction": "decide",
                              "cmd_vel": "drive"}

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,62}$")
_HOST_RE = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                      r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


@dataclass(frozen=True)
class Pki:
    """Where ``create_pki`` put things (absolute paths).

    ``bundle`` is the folder of what the target machine needs: ``OUT_DIR/install`` with
    ``--install-dir`` (the CA certificate and each service's certificate, key and config,
    never the CA's key), else ``OUT_DIR`` itself.
    """

    out_dir: Path
    ca_cert: Path
    ca_key: Path
    certs: dict[str, tuple[Path, Path]]  # service -> (certificate, private key)
    configs: dict[str, Path]  # service -> Zenoh JSON5 config
    bundle: Path

    def bundle_files(self) -> list[Path]:
        """The files of ``bundle`` this run wrote: ca.pem, then per service .pem .key .json5."""
        files = [self.bundle / "ca.pem"]
        for name, (cert, key) in self.certs.items():
            files += [cert, key, self.configs[name]]
        return files


def validate_services(services: Iterable[str]) -> tuple[str, ...]:
    names = tuple(s.strip() for s in services if s.strip())
    if not names:
        raise CertError("no service names given: pass e.g. --services camera,disparity,decide")
    for name in names:
        if not _NAME_RE.match(name):
            raise CertError(f"bad service name {name!r}: use letters, digits, '-', '_', '.'")
    if len(set(names)) != len(names):
        raise CertError(f"service names repeat: {','.join(names)}")
    return names


def validate_hosts(hosts: Iterable[str]) -> tuple[str, ...]:
    out = tuple(h.strip() for h in hosts if h.strip())
    if not out:
        raise CertError("no host names given: pass e.g. --hosts robot.local,192.168.1.20")
    for host in out:
        try:
            ipaddress.ip_address(host)
        except ValueError:
            if not _HOST_RE.match(host):
                raise CertError(
                    f"bad host name {host!r}: give a DNS name or an IP address") from None
    return out


def _require_cryptography() -> Any:
    try:
        from cryptography import x509
    except ImportError as exc:
        raise CertError("creating certificates needs the security extra: "
                        "pip install 'stereonav[security]'") from exc
    return x509


def _name(common_name: str, org: str) -> Any:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([
        x509.NameAttribute(NameOID.ORGANIZATION_NAME, org),
        x509.NameAttribute(NameOID.COMMON_NAME, common_name),
    ])


def _new_key() -> Any:
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _key_pem(key: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _cert_pem(cert: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return cert.public_bytes(serialization.Encoding.PEM)


def make_ca(common_name: str = "stereonav CA", *, days: int = DEFAULT_DAYS) -> tuple[bytes, bytes]:
    """A self-signed CA: (certificate PEM, PKCS#8 private key PEM)."""
    x509 = _require_cryptography()
    from cryptography.hazmat.primitives import hashes

    if days < 1:
        raise CertError(f"--days must be >= 1, got {days}")
    key = _new_key()
    now = dt.datetime.now(dt.UTC)
    name = _name(common_name, "stereonav")
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True, content_commitment=False, key_encipherment=False,
                data_encipherment=False, key_agreement=False, key_cert_sign=True,
                crl_sign=True, encipher_only=False, decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                       critical=False)
        .sign(key, hashes.SHA256())
    )
    return _cert_pem(cert), _key_pem(key)


def make_cert(ca_cert_pem: bytes, ca_key_pem: bytes, common_name: str, *,
              hosts: Sequence[str] = (), days: int = DEFAULT_DAYS) -> tuple[bytes, bytes]:
    """A leaf certificate signed by the CA, usable as TLS server and client.

    Its subjectAltName holds ``common_name`` (as a DNS name) and every entry of ``hosts``
    (DNS names or IP addresses): a client checks the router against these.
    """
    x509 = _require_cryptography()
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.x509.oid import ExtendedKeyUsageOID

    validate_services([common_name])
    if days < 1:
        raise CertError(f"--days must be >= 1, got {days}")
    ca_cert = x509.load_pem_x509_certificate(ca_cert_pem)
    ca_key = serialization.load_pem_private_key(ca_key_pem, password=None)
    key = _new_key()
    now = dt.datetime.now(dt.UTC)
    alt: list[Any] = [x509.DNSName(common_name)]
    for host in validate_hosts(hosts) if hosts else ():
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            if host != common_name:
                alt.append(x509.DNSName(host))
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(common_name, "stereonav"))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(min(now + dt.timedelta(days=days), ca_cert.not_valid_after_utc))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True, content_commitment=False, key_encipherment=False,
                data_encipherment=False, key_agreement=True, key_cert_sign=False,
                crl_sign=False, encipher_only=False, decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(
            x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                   ExtendedKeyUsageOID.CLIENT_AUTH]),
            critical=False,
        )
        .add_extension(x509.SubjectAlternativeName(alt), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    return _cert_pem(cert), _key_pem(key)


def common_name_of(cert_pem: bytes) -> str:
    x509 = _require_cryptography()
    from cryptography.x509.oid import NameOID

    cert = x509.load_pem_x509_certificate(cert_pem)
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


# ----------------------------------------------------------------------------- configs

#: identities that only read (subscribe, query): they declare no token, queryable or reply
READ_ONLY: tuple[str, ...] = ("laptop",)


def owned_keys(name: str) -> dict[str, list[str]]:
    """The keys identity ``name`` may declare on, by message kind (the router's ingress).

    A service owns its liveliness token ``stereonav/*/alive/<name>`` and its status
    queryable (and the replies it sends) ``stereonav/*/status/<name>``, each also with
    anything below (``/**``, e.g. an instance id); a read-only identity owns nothing.
    """
    if name in READ_ONLY:
        return {}
    return {
        "liveliness_token": [f"stereonav/*/alive/{name}/**"],
        "declare_queryable": [f"stereonav/*/status/{name}/**"],
        "reply": [f"stereonav/*/status/{name}/**"],
    }


def access_control(services: Iterable[str] = DEFAULT_SERVICES) -> dict[str, Any]:
    """The router's access control: who may publish, declare and answer where.

    Default deny. Every known identity (certificate common name) may subscribe, query and
    ask for liveliness under ``stereonav/**`` and receive everything (egress). On ingress
    each identity may put only on its own topic (``camera`` on ``pair``, ``disparity`` on
    ``disparity``, ``decide`` on ``direction``, ``drive`` on ``cmd_vel``), and declare
    liveliness tokens, status queryables and replies only on its own keys
    (:func:`owned_keys`): only ``disparity`` may say ``alive/disparity`` or answer
    ``status/disparity``. ``laptop`` (status, echo, view, record) only reads. An identity
    not listed matches no subject and gets nothing.
    """
    given = validate_services(services)
    # the standard identities always, whichever of them this run creates certificates for
    # (the laptop's are often made later, with --ca-dir)
    names = [n for n in dict.fromkeys([*DEFAULT_SERVICES, *given]) if n != "router"]
    rules: list[dict[str, Any]] = [
        {
            "id": "egress-all",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put", "delete", "declare_subscriber", "query", "reply",
                         "declare_queryable", "liveliness_token", "liveliness_query",
                         "declare_liveliness_subscriber"],
            "key_exprs": ["stereonav/**"],
        },
        {
            "id": "ingress-read",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber", "query", "liveliness_query",
                         "declare_liveliness_subscriber"],
            "key_exprs": ["stereonav/**"],
        },
    ]
    policies: list[dict[str, Any]] = [
        {"id": "everyone", "rules": ["egress-all", "ingress-read"],
         "subjects": [f"cn-{n}" for n in names]},
    ]
    for topic, publisher in PUBLISHERS.items():
        if publisher not in names:
            continue
        rules.append({
            "id": f"put-{topic}",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put", "delete"],
            "key_exprs": [f"stereonav/*/{topic}"],
        })
        policies.append({"id": f"{publisher}-puts-{topic}", "rules": [f"put-{topic}"],
                         "subjects": [f"cn-{publisher}"]})
    for name in names:
        owned = owned_keys(name)
        if not owned:
            continue
        ids = []
        for kind, key_exprs in owned.items():
            rule_id = f"{name}-{kind}"
            rules.append({"id": rule_id, "permission": "allow", "flows": ["ingress"],
                          "messages": [kind], "key_exprs": key_exprs})
            ids.append(rule_id)
        policies.append({"id": f"{name}-own-keys", "rules": ids, "subjects": [f"cn-{name}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{"id": f"cn-{n}", "cert_common_names": [n]} for n in names],
        "policies": policies,
    }


def _tls_section(ca: str, cert: str, key: str, *, listener: bool) -> dict[str, Any]:
    tls: dict[str, Any] = {
        "root_ca_certificate": ca,
        "enable_mtls": True,
        "verify_name_on_connect": True,
        "close_link_on_expiration": True,
    }
    if listener:
        tls["listen_certificate"] = cert
        tls["listen_private_key"] = key
    tls["connect_certificate"] = cert
    tls["connect_private_key"] = key
    return tls


#: connect/reconnect timings shared by every shipped config (see docs/deploy.md)
CONNECT_RETRY: dict[str, Any] = {
    "timeout_ms": -1,  # wait for the router as long as it takes
    "exit_on_failure": False,
    "retry": {"period_init_ms": 100, "period_max_ms": 250, "period_increase_factor": 1.5},
}
#: link lease: a silent peer (hung, unplugged) is dropped after this many ms
LEASE_MS = 1000
KEEP_ALIVE = 4  # keep-alive messages per lease (one every 250 ms)
#: the largest message a link accepts (Zenoh's default is 1 GiB): the largest pair the
#: services accept by default (1920 x 1200 bgr8, 13.9 MB) fits; raise it with --max-size
MAX_MESSAGE_SIZE = 16 << 20
#: a link open (TCP + TLS + Zenoh handshake) not done by then is abandoned and retried
OPEN_TIMEOUT_MS = 2000


def _transport(tls: dict[str, Any]) -> dict[str, Any]:
    return {
        "unicast": {"open_timeout": OPEN_TIMEOUT_MS, "accept_timeout": OPEN_TIMEOUT_MS},
        "link": {
            "protocols": ["tls"],
            "tx": {"lease": LEASE_MS, "keep_alive": KEEP_ALIVE},
            "rx": {"max_message_size": MAX_MESSAGE_SIZE},
            "tls": tls,
        },
    }


def router_config(ca: str, cert: str, key: str, *,
                  listen: Sequence[str] = (DEFAULT_ROUTER_LISTEN,),
                  services: Iterable[str] = DEFAULT_SERVICES) -> dict[str, Any]:
    """Zenoh config for the robot's router: TLS only, mutual TLS, access control."""
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": []},
        "scouting": {"delay": 0, "multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": _transport(_tls_section(ca, cert, key, listener=True)),
        "access_control": access_control(services),
    }


def client_config(ca: str, cert: str, key: str, *,
                  connect: Sequence[str] = (DEFAULT_CONNECT,)) -> dict[str, Any]:
    """Zenoh config for a service (client of the router) with its own certificate."""
    return {
        "mode": "client",
        "connect": {"endpoints": list(connect), **CONNECT_RETRY},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": _transport(_tls_section(ca, cert, key, listener=False)),
    }


def dump_json5(config: dict[str, Any], header: str = "") -> str:
    """JSON is valid JSON5; a ``//`` header says what the file is."""
    lines = [f"// {line}".rstrip() for line in header.strip().splitlines()] if header else []
    return "\n".join([*lines, json.dumps(config, indent=2), ""])


def _write(path: Path, data: bytes, *, private: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if private:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(path, 0o600)
    else:
        path.write_bytes(data)


def create_pki(out_dir: str | os.PathLike[str], *,
               services: Sequence[str] = DEFAULT_SERVICES,
               hosts: Sequence[str] = DEFAULT_HOSTS,
               days: int = DEFAULT_DAYS,
               connect: Sequence[str] = (),
               listen: Sequence[str] = (DEFAULT_ROUTER_LISTEN,),
               ca_dir: str | os.PathLike[str] | None = None,
               install_dir: str | os.PathLike[str] | None = None,
               force: bool = False) -> Pki:
    """Write ca.pem/ca.key, <service>.pem/.key and <service>.json5 into ``out_dir``.

    With ``ca_dir`` an existing CA (ca.pem + ca.key there) signs the new certificates
    instead of a new one (to add a service later). Refuses to overwrite existing files
    unless ``force``. Paths inside the configs are absolute: ``out_dir``, or ``install_dir``
    when the files will be copied there on another machine (e.g. /etc/stereonav/certs on
    the robot): then the machine's files (ca.pem and the services' .pem, .key, .json5) go
    to ``out_dir/install/``, the folder to copy, and the CA (ca.pem, ca.key) stays in
    ``out_dir``. The service configs connect to ``connect`` (default
    ``tls/<first host>:7447``).
    """
    names = validate_services(services)
    host_names = validate_hosts(hosts)
    if days < 1:
        raise CertError(f"--days must be >= 1, got {days}")
    out = Path(out_dir).expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise CertError(f"{out} exists and is not a folder")
    base = Path(install_dir).expanduser() if install_dir is not None else out
    if not base.is_absolute():
        raise CertError(f"--install-dir must be an absolute path, got {install_dir}")
    bundle = out / "install" if install_dir is not None else out
    targets = [bundle / f"{n}{ext}" for n in names for ext in (".pem", ".key", ".json5")]
    if bundle != out:
        targets.append(bundle / "ca.pem")
    if ca_dir is None:
        targets += [out / "ca.pem", out / "ca.key"]
    if not force:
        existing = [str(p) for p in targets if p.exists()]
        if existing:
            raise CertError(f"{existing[0]} exists: pick an empty folder or pass --force")

    if ca_dir is None:
        ca_cert_pem, ca_key_pem = make_ca(days=days)
        ca_cert, ca_key = out / "ca.pem", out / "ca.key"
        _write(ca_cert, ca_cert_pem)
        _write(ca_key, ca_key_pem, private=True)
    else:
        ca_cert, ca_key = Path(ca_dir).expanduser().resolve() / "ca.pem", \
            Path(ca_dir).expanduser().resolve() / "ca.key"
        try:
            ca_cert_pem, ca_key_pem = ca_cert.read_bytes(), ca_key.read_bytes()
        except OSError as exc:
            raise CertError(f"cannot read the CA in {ca_dir}: {exc.strerror}") from exc
        if ca_cert.parent != out:
            _write(out / "ca.pem", ca_cert_pem)
            ca_cert = out / "ca.pem"
    if bundle != out:
        _write(bundle / "ca.pem", ca_cert_pem)   # the certificate only: ca.key stays in out

    certs: dict[str, tuple[Path, Path]] = {}
    for name in names:
        cert_pem, key_pem = make_cert(ca_cert_pem, ca_key_pem, name,
                                      hosts=host_names if name == "router" else (), days=days)
        cert_path, key_path = bundle / f"{name}.pem", bundle / f"{name}.key"
        _write(cert_path, cert_pem)
        _write(key_path, key_pem, private=True)
        certs[name] = (cert_path, key_path)
    configs: dict[str, Path] = {}
    rendered = render_configs(base, names, connect=connect or (f"tls/{host_names[0]}:7447",),
                              listen=listen, ca=base / "ca.pem")
    for name, text in rendered.items():
        config_path = bundle / f"{name}.json5"
        _write(config_path, text.encode())
        configs[name] = config_path
        log.info("wrote %s", config_path)
    return Pki(out, ca_cert, ca_key, certs, configs, bundle)


def render_configs(cert_dir: str | os.PathLike[str], services: Sequence[str] = DEFAULT_SERVICES,
                   *, connect: Sequence[str] = (DEFAULT_CONNECT,),
                   listen: Sequence[str] = (DEFAULT_ROUTER_LISTEN,),
                   ca: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """JSON5 text of each service's config, for certificates in ``cert_dir``.

    ``<cert_dir>/<name>.pem`` and ``.key`` are the identity, ``ca`` (default
    ``<cert_dir>/ca.pem``) the CA. Used by ``create_pki`` and for deploy/tls/ (with
    ``cert_dir=/etc/stereonav/certs``).
    """
    names = validate_services(services)
    base = Path(cert_dir)
    ca_path = str(ca if ca is not None else base / "ca.pem")
    out: dict[str, str] = {}
    for name in names:
        cert, key = str(base / f"{name}.pem"), str(base / f"{name}.key")
        if name == "router":
            conf = router_config(ca_path, cert, key, listen=listen, services=names)
            header = ("stereonav router: TLS only, mutual TLS, access control by certificate "
                      "common name.\n"
                      f"stereonav router --config {base / 'router.json5'}")
        else:
            conf = client_config(ca_path, cert, key, connect=connect)
            header = (f"stereonav identity {name!r}: client of the router over mutual TLS.\n"
                      f"stereonav {name if name in PUBLISHERS.values() else 'status'} "
                      f"--config {base / (name + '.json5')}")
        out[name] = dump_json5(conf, header)
    return out


#: where the shipped secure configs (deploy/tls/) expect the files of ``stereonav certs``
SHIPPED_CERT_DIR = "/etc/stereonav/certs"


def shipped_configs() -> dict[str, str]:
    """The text of deploy/tls/<name>.json5 (tests check the shipped files equal it).

    Regenerate the folder with ``python -c "from stereonav.common.security.certs import
    write_shipped_configs;
    write_shipped_configs('deploy/tls')"``.
    """
    return render_configs(SHIPPED_CERT_DIR, DEFAULT_SERVICES, connect=(DEFAULT_CONNECT,))


def write_shipped_configs(folder: str | os.PathLike[str]) -> None:
    for name, text in shipped_configs().items():
        _write(Path(folder) / f"{name}.json5", text.encode())
