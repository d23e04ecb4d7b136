"""The viewer's host and port are checked as input (issue 8, class 8).

A port outside 1..65535 is refused before any server starts (it used to be printed while
the server listened on another), and a host that does not resolve, or is no address of
this machine, is reported as a bad host (it used to be "port in use").
"""

from __future__ import annotations

import pytest

from robots.viz.errors import BadHostError, InvalidPortError, PortInUseError, VizError
from robots.viz.server import check_address, start_server
from scenarios.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.mark.parametrize("port", [70000, 0, -1, 65536, True, "7000", 7000.0])
def test_a_port_outside_1_to_65535_is_bad_input(port):
    with pytest.raises(InvalidPortError) as info:
        start_server(port=port, zmq_port=None)
    assert isinstance(info.value, ValueError) and isinstance(info.value, VizError)
    assert "1..65535" in str(info.value) and repr(port) in str(info.value)
    with pytest.raises(InvalidPortError, match="zmq port"):
        check_address(port=None, zmq_port=port)


def test_valid_addresses_pass_the_check():
    for host in ("127.0.0.1", "localhost", "0.0.0.0", "::", ""):
        check_address(host, 1, 65535)
    check_address("127.0.0.1", None, None)


@pytest.mark.parametrize("host", ["no-such-host.invalid", "300.1.2.3", "bad host\n"])
def test_a_host_that_does_not_resolve_is_a_bad_host_not_a_port_in_use(host):
    with pytest.raises(BadHostError) as info:
        start_server(host=host, port=None, zmq_port=None)
    assert not isinstance(info.value, PortInUseError)
    assert "does not resolve" in str(info.value) and "in use" not in str(info.value)


def test_an_address_of_another_machine_is_a_bad_host(tmp_path):
    pytest.importorskip("meshcat")
    with pytest.raises(BadHostError) as info:  # resolves, but no interface has it
        start_server(host="192.0.2.1", port=None, zmq_port=None,
                     log_path=tmp_path / "server.log", timeout=30)
    assert not isinstance(info.value, PortInUseError)
    assert "192.0.2.1" in str(info.value) and "in use" not in str(info.value)


@pytest.mark.parametrize(("flag", "value", "needles"), [
    ("--viz-port", "70000", ("70000", "65535")),
    ("--viz-host", "no-such-host.invalid", ("viewer host 'no-such-host.invalid' does not "
                                            "resolve",)),
])
def test_cli_reports_a_bad_viewer_address_in_one_line(tmp_path, capsys, flag, value, needles):
    try:
        code = main(["run", "paper-fig4", "--controller", "pd", "--set", "duration=0.2",
                     "--out", str(tmp_path), "--viz", "--viz-once", flag, value])
    except SystemExit as exc:  # the CLI's own argument check (exit 2, before any run)
        code = exc.code
    captured = capsys.readouterr()
    # 2: the CLI checked it as input; 3: start_server refused it (results are written).
    assert code in (2, 3), captured.err
    lines = [line for line in captured.err.splitlines() if value in line]
    assert len(lines) == 1 and all(n in lines[0] for n in needles), captured.err
    assert "in use" not in captured.err and "Traceback" not in captured.err
    assert "meshcat viewer:" not in captured.out  # nothing listens anywhere
    assert code == 2 or (tmp_path / "metrics.json").exists()
