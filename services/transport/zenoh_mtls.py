"""mTLS for the Zenoh wire (issue 10, part 5): a CA, one certificate per role, TLS configs with the ACL.

``lesc auth init DIR --tls`` writes, for routers reachable under the names given with ``--host``:

* ``ca.pem`` — the cluster's certificate authority (its key is thrown away: rerun to re-issue);
* ``<name>.pem`` / ``<name>.key`` for the router and every role of :data:`services.transport.zenoh_auth.ROLES` —
  an ECDSA P-256 certificate whose subject CN is the role's ACL user name (the router's also carries the
  subjectAltNames ``localhost``, ``router``, ``127.0.0.1``, ``::1`` and every ``--host``);
* ``router.json5`` — listens on TLS only (``transport/link/protocols: ["tls"]``), demands a client
  certificate of this CA (``enable_mtls``) and carries :func:`services.transport.zenoh_auth.access_control` keyed by
  ``cert_common_names`` — the same rules as the password mode;
* ``<role>.json5`` — TLS only, the role's certificate and key, the router's name verified against the CA.

Endpoints stay on the command line: ``lesc router --listen tls/0.0.0.0:7447``, ``lesc <role> --connect
tls/HOST:7447``; ``lesc train --zenoh-config-dir DIR`` picks a ``tls/127.0.0.1:PORT`` endpoint itself.
The certificates are made with the ``openssl`` command line tool (no Python dependency).
"""

from __future__ import annotations

import ipaddress
import json
import secrets
import shutil
import subprocess
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from services.transport.zenoh_auth import ROLES, access_control

ROUTER_NAMES = ("localhost", "router", "127.0.0.1", "::1")
"""SubjectAltNames of the router certificate besides ``--host``: loopback and the compose service name."""
CA_CN = "lesc-ca"


def _openssl(args: list[str], cwd: Path) -> None:
    exe = shutil.which("openssl") or "/usr/bin/openssl"
    try:
        subprocess.run([exe, *args], cwd=cwd, check=True, capture_output=True, text=True, timeout=60)
    except FileNotFoundError:
        raise RuntimeError("lesc auth init --tls needs the openssl command line tool") from None
    except subprocess.CalledProcessError as exc:
        raise RuntimeError(f"openssl {args[0]} failed: {exc.stderr.strip()}") from None


def _san(names: Iterable[str]) -> str:
    out: list[str] = []
    for name in dict.fromkeys(names):
        try:
            out.append(f"IP:{ipaddress.ip_address(name)}")
        except ValueError:
            out.append(f"DNS:{name}")
    return ",".join(out)


def make_certificates(out_dir: Path, names: Iterable[str], router_hosts: Iterable[str] = (),
                      days: int = 365, ca_dir: Path | None = None) -> dict[str, Path]:
    """Make a CA and sign one certificate per name (CN = the name) into ``out_dir``: ``ca.pem`` and
    ``<name>.pem`` / ``<name>.key``. The name ``router`` gets server use and the subjectAltNames of
    :data:`ROUTER_NAMES` plus ``router_hosts``; the others are client certificates. The CA key lives in
    ``ca_dir`` (default: a temporary directory, deleted afterwards)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {"ca": out_dir / "ca.pem"}
    with tempfile.TemporaryDirectory(prefix="lesc-ca-") as tmp_s:
        work = Path(ca_dir) if ca_dir is not None else Path(tmp_s)
        work.mkdir(parents=True, exist_ok=True)
        ca_key = work / "ca.key"
        ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
        _openssl(["req", "-x509", "-new", *ec, "-keyout", str(ca_key), "-out", str(paths["ca"]),
                  "-days", str(days), "-subj", f"/CN={CA_CN}",
                  "-addext", "basicConstraints=critical,CA:TRUE",
                  "-addext", "keyUsage=critical,keyCertSign,cRLSign"], work)
        for name in names:
            key, cert = out_dir / f"{name}.key", out_dir / f"{name}.pem"
            csr, ext = Path(tmp_s) / f"{name}.csr", Path(tmp_s) / f"{name}.ext"
            lines = ["basicConstraints=critical,CA:FALSE", "keyUsage=critical,digitalSignature",
                     "subjectKeyIdentifier=hash", "authorityKeyIdentifier=keyid"]
            if name == "router":
                lines += ["extendedKeyUsage=serverAuth,clientAuth",
                          f"subjectAltName={_san([*ROUTER_NAMES, *router_hosts])}"]
            else:
                lines += ["extendedKeyUsage=clientAuth"]
            ext.write_text("\n".join(lines) + "\n")
            _openssl(["req", "-new", *ec, "-keyout", str(key), "-out", str(csr), "-subj", f"/CN={name}"], work)
            _openssl(["x509", "-req", "-in", str(csr), "-CA", str(paths["ca"]), "-CAkey", str(ca_key),
                      "-set_serial", str(secrets.randbits(127) | 1),
                      "-days", str(days), "-sha256", "-extfile", str(ext), "-out", str(cert)], work)
            paths[f"{name}.key"], paths[f"{name}.pem"] = key, cert
    return paths


def _tls(base: str, role: str, server: bool) -> dict[str, Any]:
    side = "listen" if server else "connect"
    tls: dict[str, Any] = {"root_ca_certificate": f"{base}/ca.pem", f"{side}_certificate": f"{base}/{role}.pem",
                           f"{side}_private_key": f"{base}/{role}.key", "enable_mtls": True}
    if not server:
        tls["verify_name_on_connect"] = True
    return {"transport": {"link": {"protocols": ["tls"], "tls": tls}}}


def write_tls_configs(out_dir: Path, mount_dir: str | None = None, router_hosts: Iterable[str] = (),
                      days: int = 365) -> dict[str, Path]:
    """Write the CA, certificates and keys, ``router.json5`` and one ``<role>.json5`` per role into
    ``out_dir``; returns the paths. ``mount_dir`` is where the processes will see the directory (e.g.
    ``/secrets`` in docker-compose; default: ``out_dir`` itself, absolute). Keys are readable by their
    owner only (0600), ``mount_dir`` or not; certificates are public (0644)."""
    out_dir = Path(out_dir)
    paths = make_certificates(out_dir, ["router", *ROLES], router_hosts=router_hosts, days=days)
    base = mount_dir.rstrip("/") if mount_dir else str(out_dir.resolve())
    router = {**_tls(base, "router", server=True), "access_control": access_control("cert_common_names")}
    paths["router"] = out_dir / "router.json5"
    paths["router"].write_text("// lesc router: TLS only, client certificates of ca.pem (mTLS) and the ACL keyed "
                               "by certificate CN (services/transport/zenoh_mtls.py)\n"
                               + json.dumps(router, indent=2) + "\n")
    for role in ROLES:
        paths[role] = out_dir / f"{role}.json5"
        paths[role].write_text(f"// lesc {role}: TLS only, its certificate (CN={role}) for the router "
                               "(services/transport/zenoh_mtls.py)\n" + json.dumps(_tls(base, role, server=False),
                                                                       indent=2) + "\n")
    for name, p in paths.items():
        p.chmod(0o600 if name.endswith(".key") else 0o644)  # private keys: owner only, always
    return paths


def uses_tls(auth_dir: Path | None) -> bool:
    """True when ``auth_dir`` holds the configs of ``lesc auth init --tls`` (its roles connect over TLS)."""
    if auth_dir is None:
        return False
    import json5

    try:
        conf = json5.loads((Path(auth_dir) / "monitor.json5").read_text())
    except (OSError, ValueError):
        return False
    return "tls" in conf.get("transport", {}).get("link", {})
