"""docker-compose.yml and the Dockerfile, checked without a Docker engine.

The compose file is parsed as YAML; each service's command must start a module that
exists, and its flags must be accepted by that process's own argparse parser (built
with its ``build_parser()``), with the values the containers need: everything bound to
0.0.0.0, peers named by service name, one network, UDP ports that match the flags.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml", reason="PyYAML is needed to read docker-compose.yml")

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"
SERVICES = {"sim": "simulator", "fc": "firmware_py", "gcs": "gcs"}
"""The services of a plain ``docker compose up`` and the module each one runs."""
PROFILED = {"fleet": "quadsitl"}
"""Services that start only when asked for (their profile), and their modules."""
ALL_SERVICES = {**SERVICES, **PROFILED}
PUBLISHED_VEHICLES = 10
"""How many vehicles of the fleet service have their sockets published on the host."""
HOST_GATEWAY = "host.docker.internal"

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def _interpolate(text: str) -> str:
    """Compose's ``${VAR:-default}`` / ``${VAR-default}`` with the defaults (no env)."""
    def default(m: re.Match) -> str:
        if m.group(2) is None:
            raise AssertionError(f"{m.group(0)} in docker-compose.yml has no default")
        return m.group(2)
    return re.sub(r"\$\{(\w+)(?::?-([^}]*))?\}", default, text)


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def _argv(compose: dict, service: str) -> list[str]:
    command = compose["services"][service]["command"]
    assert isinstance(command, list), f"{service}: command should be an exec-form list"
    return [_interpolate(str(part)) for part in command]


PARSERS = {"simulator": "simulator.__main__", "firmware_py": "firmware_py.fc_args",
           "gcs": "gcs.cli", "quadsitl": "quadsitl.cli"}
"""Where ``python -m PACKAGE`` gets its argument parser (``build_parser()``)."""


def _parse(module: str, args: list[str]):
    """``args`` parsed by the ``build_parser()`` of ``python -m module`` (fails on a
    rejected flag)."""
    parser = importlib.import_module(PARSERS[module]).build_parser()
    try:
        return parser.parse_args(args)
    except SystemExit as exc:
        pytest.fail(f"python -m {module} rejects the compose arguments {args} (exit {exc.code})")


def _expand(text: str) -> list[int]:
    """``"18570"`` or a range ``"18570-18579"`` as the ports it names."""
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def _udp_ports(entries) -> list[tuple[int, int]]:
    """``ports:`` entries "HOST:CONTAINER/udp" (or ranges of both) as (host, container)
    pairs."""
    pairs = []
    for entry in entries:
        text, _, proto = str(entry).partition("/")
        assert proto == "udp", f"port {entry!r}: the stack speaks UDP only"
        host, _, container = text.rpartition(":")
        hosts, containers = _expand(host.rpartition(":")[2]), _expand(container)
        assert len(hosts) == len(containers), f"port {entry!r}: ranges of unequal length"
        pairs += list(zip(hosts, containers))
    return pairs


def _exposed(service: dict) -> set[int]:
    out = set()
    for entry in service.get("expose", []):
        port, _, proto = str(entry).partition("/")
        assert proto == "udp", f"expose {entry!r}: the stack speaks UDP only"
        out.update(_expand(port))
    return out


def _gcs_url_port(url: str) -> int:
    m = re.fullmatch(r"udpin:0\.0\.0\.0:(\d+)", url)
    assert m, f"gcs --url {url!r}: should listen on all interfaces (udpin:0.0.0.0:PORT)"
    return int(m.group(1))


# Structure ------------------------------------------------------------------------------
def test_compose_has_the_three_services_and_the_fleet_behind_its_profile(compose):
    services = compose["services"]
    assert set(services) == set(ALL_SERVICES)
    assert {name for name, s in services.items() if not s.get("profiles")} == set(SERVICES)
    assert services["fleet"]["profiles"] == ["fleet"]


@pytest.mark.parametrize("service", sorted(ALL_SERVICES))
def test_service_is_built_from_the_repository(compose, service):
    build = compose["services"][service]["build"]
    context = build if isinstance(build, str) else build.get("context", ".")
    assert (ROOT / context).resolve() == ROOT


def _dockerfile_instructions() -> list[tuple[str, str]]:
    """The Dockerfile's instructions as (KEYWORD, rest), continuation lines joined and
    comments dropped, as the engine reads them."""
    text = re.sub(r"\\\n", "", (ROOT / "Dockerfile").read_text())
    out = []
    for line in text.splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            keyword, _, rest = line.strip().partition(" ")
            out.append((keyword.upper(), rest.strip()))
    return out


def test_dockerfile_installs_the_project_on_python_slim():
    steps = _dockerfile_instructions()
    assert steps[0] == ("FROM", "python:3.11-slim")
    assert any(k == "RUN" and re.match(r"pip install (--\S+ )*\.(\s|$)", rest)
               for k, rest in steps)


def test_dockerfile_installs_the_dependencies_before_it_copies_the_source():
    """An edit of the source must not re-install every dependency: pyproject.toml is
    copied alone, the dependencies installed from it, and only then the source copied
    and the project installed without them."""
    steps = _dockerfile_instructions()
    copies = [k for k, (keyword, rest) in enumerate(steps) if keyword == "COPY"]
    source = next(k for k in copies if steps[k][1].split()[0] == ".")
    first = steps[copies[0]][1].split()
    assert copies[0] < source and first[:-1] == ["pyproject.toml"], steps[copies[0]]
    between = [rest for keyword, rest in steps[copies[0] + 1:source] if keyword == "RUN"]
    assert any("pip install -r" in rest for rest in between), between
    after = [rest for keyword, rest in steps[source + 1:] if keyword == "RUN"]
    assert any(re.match(r"pip install .*--no-deps.* \.(\s|$)", rest) for rest in after)


@pytest.mark.skipif(sys.version_info < (3, 11), reason="the image's Python has tomllib")
def test_dockerfile_dependency_list_is_the_projects(tmp_path):
    """The dependency layer's requirements are pyproject's build requirements and
    dependencies, read by the same one-line program the image runs."""
    import shutil
    import subprocess

    (run,) = [rest for keyword, rest in _dockerfile_instructions()
              if keyword == "RUN" and "requirements.txt" in rest]
    program = re.match(r'python -c "(.*?)"\s*>', run).group(1)  # sh passes its backslash-n on
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    listed = subprocess.run([sys.executable, "-c", program],
                            cwd=tmp_path, capture_output=True, text=True, check=True)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    wanted = project["build-system"]["requires"] + project["project"]["dependencies"]
    assert listed.stdout.splitlines() == wanted


def test_dockerignore_keeps_the_venv_and_git_out_of_the_image():
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignored and ".git" in ignored


def test_all_services_share_one_declared_network(compose):
    declared = set(compose.get("networks") or {})
    for name, service in compose["services"].items():
        nets = service.get("networks")
        nets = set(nets) if nets is not None else set()
        assert nets and nets <= declared, f"{name}: networks {nets}, declared {declared}"
    common = set.intersection(*(set(s["networks"]) for s in compose["services"].values()))
    assert common, "no network common to all services"


def test_fc_starts_after_the_plant(compose):
    depends = compose["services"]["fc"].get("depends_on", [])
    assert "sim" in depends


def test_fc_does_not_pull_in_the_ground_station(compose):
    """`docker compose up sim fc` starts those two only (a dependency would start gcs,
    which gives up after 60 s without telemetry when the telemetry goes elsewhere)."""
    depends = compose["services"]["fc"].get("depends_on", [])
    assert "gcs" not in depends  # a list or a mapping of service names


# Commands -------------------------------------------------------------------------------
@pytest.mark.parametrize("service", sorted(ALL_SERVICES))
def test_command_runs_an_existing_module(compose, service):
    argv = _argv(compose, service)
    assert argv[:3] == ["python", "-m", ALL_SERVICES[service]], argv
    assert importlib.util.find_spec(f"{ALL_SERVICES[service]}.__main__") is not None


def test_gcs_module_is_the_quad_gcs_script():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["quad-gcs"] == "gcs.__main__:main"  # so `python -m gcs` == `quad-gcs`


def test_sim_command_is_accepted_and_serves_all_interfaces_in_real_time(compose):
    args = _parse("simulator", _argv(compose, "sim")[3:])
    assert args.bind == "0.0.0.0"
    assert args.realtime is True
    assert _exposed(compose["services"]["sim"]) == {args.port}


def test_fc_command_is_accepted_and_names_its_peers_by_service(compose):
    services = compose["services"]
    fc = _parse("firmware_py", _argv(compose, "fc")[3:])
    sim = _parse("simulator", _argv(compose, "sim")[3:])
    assert fc.sim == ("sim", sim.port)
    assert fc.gcs == ("gcs", _gcs_url_port(_argv(compose, "gcs")[4]))
    assert fc.api == (HOST_GATEWAY, 14540)  # MAVSDK on the host, PX4's API port
    assert f"{HOST_GATEWAY}:host-gateway" in services["fc"].get("extra_hosts", [])
    for bind in (fc.hil_bind, fc.gcs_bind, fc.api_bind):
        assert bind[0] == "0.0.0.0"
    assert fc.hil_bind[1] == 0
    assert fc.no_api is False
    assert fc.controller == "pid"  # QUAD_CONTROLLER picks another law


def test_fc_publishes_the_ports_it_binds(compose):
    fc = _parse("firmware_py", _argv(compose, "fc")[3:])
    service = compose["services"]["fc"]
    bound = {fc.gcs_bind[1], fc.api_bind[1]}
    assert set(_udp_ports(service["ports"])) == {(p, p) for p in bound}
    assert _exposed(service) == bound


def test_gcs_listens_where_the_fc_sends_telemetry(compose):
    argv = _argv(compose, "gcs")
    assert argv[3] == "--url" and argv[-1] == "watch", argv
    port = _gcs_url_port(argv[4])
    assert port == 14550
    assert _exposed(compose["services"]["gcs"]) == {port}
    assert "ports" not in compose["services"]["gcs"]  # 14550 on the host is QGC's


def test_gcs_command_is_accepted_by_the_planned_cli(compose):
    args = _parse("gcs", _argv(compose, "gcs")[3:])
    assert args.url == "udpin:0.0.0.0:14550"


def test_interpolation_defaults_send_gcs_telemetry_to_the_gcs_service():
    assert _interpolate("${QUAD_GCS_HOST:-gcs}:14550") == "gcs:14550"
    with pytest.raises(AssertionError):
        _interpolate("${NO_DEFAULT}")


# The fleet --------------------------------------------------------------------------------
def _fleet_plan(compose: dict, vehicles: int | None = None):
    """The fleet service's parsed ``quadsitl up`` and its vehicles (``vehicles`` in
    place of QUAD_VEHICLES's default when given)."""
    from quadsitl.cli import up_config
    from quadsitl.fleet_command import fleet_plan

    argv = _argv(compose, "fleet")[3:]
    if vehicles is not None:
        argv[argv.index("--vehicles") + 1] = str(vehicles)
    args = _parse("quadsitl", argv)
    return args, fleet_plan(args, up_config(args))


def test_fleet_runs_several_vehicles_bound_to_all_interfaces(compose):
    args, plan = _fleet_plan(compose)
    assert args.command == "up" and args.bind == "0.0.0.0"
    assert plan is not None and 2 <= len(plan) <= PUBLISHED_VEHICLES
    assert [c.sysid for c in plan] == list(range(1, len(plan) + 1))


def test_fleet_sends_every_vehicles_telemetry_to_the_host(compose):
    args, plan = _fleet_plan(compose)
    assert args.gcs_host == HOST_GATEWAY
    assert f"{HOST_GATEWAY}:host-gateway" in compose["services"]["fleet"]["extra_hosts"]
    assert {c.gcs_port for c in plan} == {14550}  # one QGroundControl sees all
    assert [c.api_port for c in plan] == [14540 + k for k in range(len(plan))]


def test_fleet_publishes_the_sockets_of_its_first_ten_vehicles(compose):
    _, plan = _fleet_plan(compose, PUBLISHED_VEHICLES)
    bound = {p for c in plan for p in (c.gcs_bind_port, c.api_bind_port)}
    service = compose["services"]["fleet"]
    assert set(_udp_ports(service["ports"])) == {(p, p) for p in bound}
    assert _exposed(service) == bound


def test_fleet_and_the_single_vehicle_are_not_started_together(compose):
    """They publish the same host ports (PX4's 18570, 14580): the fleet only when asked."""
    services = compose["services"]
    fleet = {h for h, _ in _udp_ports(services["fleet"]["ports"])}
    fc = {h for h, _ in _udp_ports(services["fc"]["ports"])}
    assert fleet & fc and services["fleet"].get("profiles")
