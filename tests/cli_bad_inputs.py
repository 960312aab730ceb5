"""The table of bad command-line inputs: each must exit 2 with one line on stderr that names the parameter.

Used by ``tests/test_cli_bad_inputs.py`` and, via ``python tests/cli_bad_inputs.py``, to generate the README's
troubleshooting table (a test checks the README against it).

Placeholders in the command: ``{file}`` an existing text file, ``{dir}`` a fresh folder, ``{foreign}`` a
non-empty folder that is not a results folder, ``{earlier}`` an earlier run's results folder, ``{notdb}`` a
text file named .db, ``{emptyfile}`` an empty file, ``{cfg}`` a config TOML with the case's ``toml`` text,
``{spec}`` a sweep spec with the case's ``toml`` text.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass


@dataclass(frozen=True)
class Case:
    cmd: str  # the arguments after `rampc`
    names: str  # what the one-line message must contain (the parameter)
    toml: str = ""  # contents of {cfg} / {spec}
    fix: str = ""  # what to do (for the README table)
    in_work: str = ""  # the work function whose own checks refuse it (the library's validation at its start)


SPEC_OK = 'name = "t"\ntasks = ["circle"]\ncontrollers = ["rampc"]\nseeds = 1\n'

CASES: list[Case] = [
    # ---- counts, seeds, choices (argparse)
    *[Case(f"validate {w} --runs {v}", "--runs", fix="an integer ≥ 1") for w in ("l1", "tube")
      for v in ("-1", "0", "abc", "1.5")],
    *[Case(f"validate {w} --steps {v}", "--steps", fix="an integer ≥ 1") for w in ("l1", "tube")
      for v in ("-1", "0", "x")],
    *[Case(f"validate {w} --seed {v}", "--seed", fix="an integer in [0, 2^32)") for w in ("l1", "tube")
      for v in ("-1", "abc", "4294967296")],
    Case("validate foo", "what", fix="l1 or tube"),
    Case("validate l1 --runs 99999999999", "--runs", fix="below the limit, or --allow-large"),
    Case("track --seed -1", "--seed", fix="an integer ≥ 0"),
    Case("track --seed x", "--seed", fix="an integer ≥ 0"),
    Case("track --controller foo", "--controller", fix="one of the listed controllers"),
    Case("track --condition foo", "--condition", fix="nominal or disturbed"),
    *[Case(f"{c} --plant gazebo", "--plant", fix="quadrotor or rotorpy") for c in ("track", "obstacle",
                                                                                 "characterize", "reproduce")],
    Case("track --trajectory foo", "--trajectory", fix="all or a listed trajectory"),
    Case("track --trajectory circle --controller rampc --out {file}", "--out", fix="a folder, not a file"),
    Case("track --out {file}/sub", "--out", fix="a folder that can be created"),
    *[Case(f"obstacle --seeds {v}", "--seeds", fix="an integer ≥ 1") for v in ("0", "-3", "x", "2.5")],
    Case("obstacle --controller foo", "--controller", fix="one of the listed controllers"),
    Case("obstacle --out {file}", "--out", fix="a folder, not a file"),
    Case("obstacle --seed -5", "--seed", fix="an integer ≥ 0"),
    *[Case(f"reproduce --workers {v}", "--workers", fix="an integer ≥ 1") for v in ("0", "-1", "x", "100000")],
    Case("reproduce --seed -1", "--seed", fix="an integer ≥ 0"),
    Case("reproduce --variant faithful", "--variant", fix="ours or paper"),
    Case("reproduce --out {file}", "--out", fix="a folder"),
    Case("reproduce --out {foreign}", "--out", fix="a new or empty folder"),
    Case("reproduce --out {earlier}", "--out", fix="--force, or a new folder"),
    Case("characterize --out {file}", "--out", fix="a folder, not a file"),
    Case("characterize --seed x", "--seed", fix="an integer ≥ 0"),
    Case("nosuchcommand", "invalid choice", fix="see rampc --help"),
    Case("analyze --nosuchflag", "unrecognized arguments", fix="see rampc analyze --help"),
    # ---- configuration files
    Case("analyze --config {dir}", "--config", fix="a .toml file"),
    Case("analyze --config {dir}/missing.toml", "--config", fix="an existing file"),
    Case("analyze --config {file}", "not valid TOML", fix="valid TOML"),
    Case("analyze --config {cfg}", "unknown key", 'foo = 1\n', "only the listed keys"),
    Case("analyze --config {cfg}", "top level", 'bogus_key = 1\n', "only the listed keys"),
    Case("analyze --config {cfg}", "[mpc]", '[mpc]\nhorizonn = 5\n', "only the listed keys"),
    Case("analyze --config {cfg}", "[l1.x]", '[l1.x]\nfoo = 5\n', "only the listed keys"),
    *[Case("analyze --config {cfg}", "tracking.duration_s", f"[tracking]\nduration_s = {v}\n",
           "a finite number > 0 (≤ 3600 s)") for v in ("nan", "0", "-1", "inf", "1e9", '"x"')],
    *[Case("analyze --config {cfg}", "mpc.horizon", f"[mpc]\nhorizon = {v}\n", "an integer 1..500")
      for v in ("0", "-5", "100000", "2.5", '"x"')],
    *[Case("analyze --config {cfg}", "integration_substeps", f"integration_substeps = {v}\n",
           "an integer 10..1000") for v in ("1e9", "5", "1000000000")],
    *[Case("analyze --config {cfg}", "control_rate_hz", f"control_rate_hz = {v}\n", "a finite number > 0")
      for v in ("0", "-50", "nan", "1e9")],
    Case("track --config {cfg}", "control_rate_hz", "control_rate_hz = 0.5\n", "≥ 1 Hz (a control period ≤ 1 s)"),
    *[Case("analyze --config {cfg}", "gamma.margin", f"[gamma]\nmargin = {v}\n", "a finite number ≥ 1")
      for v in ("nan", "0.5", "inf")],
    *[Case("analyze --config {cfg}", "gamma.step_amplitudes_m", f"[gamma]\nstep_amplitudes_m = {v}\n",
           "numbers > 0") for v in ("[]", "[-1.0]")],
    Case("analyze --config {cfg}", "gamma.step_duration_s", "[gamma]\nstep_duration_s = 0\n", "> 0"),
    Case("analyze --config {cfg}", "mpc.position_min_m[0]", "[mpc]\nposition_min_m = [4.0, -3.0, 0.2]\n",
         "min < max"),
    Case("analyze --config {cfg}", "mpc.velocity_max_m_s", "[mpc]\nvelocity_max_m_s = [0.0, 2.5, 1.5]\n", "> 0"),
    Case("analyze --config {cfg}", "mpc.input_min_m[2]", "[mpc]\ninput_min_m = [-3.5, -3.5, 5.0]\n",
         "min < max"),
    Case("analyze --config {cfg}", "mpc.position_min_m", "[mpc]\nposition_min_m = [1.0, 2.0]\n", "three entries"),
    *[Case("analyze --config {cfg}", f"mpc.{k}", f"[mpc]\n{k} = {v}\n", "a finite number > 0")
      for k, v in (("q", "0"), ("r", "-1"), ("p", "nan"), ("mrpi_epsilon", "0"), ("ancillary_frequency_rad_s", "-2"))],
    Case("analyze --config {cfg}", "mpc.on_failure", '[mpc]\non_failure = "foo"\n', "raise, hold or ancillary"),
    Case("analyze --config {cfg}", "mpc.solver", '[mpc]\nsolver = "osqp"\n', "daqp"),
    Case("analyze --config {cfg}", "mpc.terminal", '[mpc]\nterminal = "x"\n', "pI or dare"),
    Case("analyze --config {cfg}", "mpc.ancillary_damping", "[mpc]\nancillary_damping = 1.5\n", "(0, 1]"),
    Case("analyze --config {cfg}", "mpc.mrpi_max_generators", "[mpc]\nmrpi_max_generators = -1\n", "≥ 0"),
    Case("analyze --config {cfg}", "mpc.tube_margin", "[mpc]\ntube_margin = 0.5\n", "[0, 0.1]"),
    Case("analyze --config {cfg}", "mpc.tube_margin", '[mpc]\ntube_margin = "Auto"\n', '"auto" or a number'),
    Case("analyze --config {cfg}", "l1.pole_damping", "[l1.x]\npole_damping = 1.5\n", "(0, 1)"),
    Case("analyze --config {cfg}", "l1.filter_bandwidth_rad_s", "[l1.y]\nfilter_bandwidth_rad_s = -1\n", "> 0"),
    Case("analyze --config {cfg}", "adaptation_gain", "[l1.z]\nadaptation_gain = 3.0\n", "in (0, 2)",
         in_work="analyze"),
    Case("analyze --config {cfg}", "z_velocity_time_constant_s", "[l1]\nz_velocity_time_constant_s = 0\n", "> 0"),
    Case("analyze --config {cfg}", "obstacle.seeds", "[obstacle]\nseeds = 0\n", "≥ 1"),
    Case("analyze --config {cfg}", "obstacle.radius_m", "[obstacle]\nradius_m = 0\n", "> 0"),
    Case("analyze --config {cfg}", "obstacle.vehicle_radius_m", "[obstacle]\nvehicle_radius_m = -1\n", "≥ 0"),
    Case("analyze --config {cfg}", "obstacle.wind_speed_m_s", "[obstacle]\nwind_speed_m_s = -1\n", "≥ 0"),
    Case("analyze --config {cfg}", "plant_model", 'plant_model = "gazebo"\n', "quadrotor or rotorpy"),
    Case("analyze --config {cfg}", "tracking.seeds", "[tracking]\nseeds = 0\n", "an integer ≥ 1"),
    Case("analyze --config {cfg}", "l1.filter_start", '[l1]\nfilter_start = "middle"\n', "equilibrium or zero"),
    Case("analyze --config {cfg}", "plant.actuator_model", '[plant]\nactuator_model = "jets"\n', "ideal or motors"),
    Case("analyze --config {cfg}", "rotorpy.vehicle", '[rotorpy]\nvehicle = "tello"\n', "hummingbird or crazyflie"),
    Case("analyze --config {cfg}", "rotorpy.mass_scale", "[rotorpy]\nmass_scale = 0\n", "a number > 0"),
    Case("analyze --config {cfg}", "tracking.trajectories", '[tracking]\ntrajectories = ["foo"]\n',
         "listed trajectories"),
    Case("analyze --config {cfg}", "tracking.trajectories", "[tracking]\ntrajectories = []\n", "at least one"),
    Case("analyze --config {cfg}", "tracking.speed_scale", "[tracking]\nspeed_scale = 0\n", "> 0"),
    Case("analyze --config {cfg}", "seed", "seed = -1\n", "an integer ≥ 0"),
    Case("analyze --config {cfg}", "plant", "[plant]\nnosuch = 1\n", "only the listed keys"),
    Case("track --trajectory circle --config {cfg}", "tracking.duration_s", "[tracking]\nduration_s = nan\n",
         "a finite number > 0"),
    Case("obstacle --config {cfg}", "obstacle.seeds", "[obstacle]\nseeds = -2\n", "≥ 1"),
    Case("validate tube --config {cfg}", "mpc.horizon", "[mpc]\nhorizon = 100000\n", "≤ 500 or --allow-large"),
    Case("reproduce --out {dir}/r --config {cfg}", "gamma.margin", "[gamma]\nmargin = nan\n", "finite ≥ 1"),
    Case("characterize --config {cfg}", "integration_substeps", "integration_substeps = 1000000000\n",
         "≤ 1000 or --allow-large"),
    # ---- sweeps
    *[Case(f"sweep {{spec}} --db {{dir}}/s.db --workers {v}", "--workers", SPEC_OK, "an integer ≥ 1")
      for v in ("0", "-1", "x")],
    *[Case("sweep {spec} --db {dir}/s.db --scheduler " + v, "--scheduler", SPEC_OK, "tcp://host:port")
      for v in ("localhost", "tcp://", "http://h:8786", "tcp://h:notaport", "tcp://h:99999")],
    Case("sweep {spec} --db {notdb}", "--db", SPEC_OK, "an SQLite file or a new path"),
    Case("sweep {spec} --db {dir}", "--db", SPEC_OK, "a file, not a folder"),
    Case("sweep {spec} --db {dir}/s.db --series-dir {file}", "--series-dir", SPEC_OK, "a writable folder"),
    Case("sweep {dir}/missing.toml", "spec", fix="an existing spec file"),
    Case("sweep {dir}", "spec", fix="a spec file, not a folder"),
    Case("sweep {file}", "not valid TOML", fix="valid TOML"),
    *[Case("sweep {spec} --db {dir}/s.db", "seeds", SPEC_OK.replace("seeds = 1", f"seeds = {v}"),
           "an integer ≥ 1 or a list of integers ≥ 0") for v in ('"abc"', "1.5", "0", "-2", "[]", "[-1]", "true")],
    Case("sweep {spec} --db {dir}/s.db", "[grid]", SPEC_OK + "grid = 5\n", "a table"),
    Case("sweep {spec} --db {dir}/s.db", "grid parameter", SPEC_OK + "[grid]\nmass_factor = []\n",
         "a non-empty list"),
    Case("sweep {spec} --db {dir}/s.db", "mpc.horizonn", SPEC_OK + "[grid]\n\"mpc.horizonn\" = [5]\n",
         "a valid key"),
    Case("sweep {spec} --db {dir}/s.db", "mpc.horizon", SPEC_OK + "[grid]\n\"mpc.horizon\" = [10, 0]\n",
         "valid values"),
    Case("sweep {spec} --db {dir}/s.db", "mass_factor", SPEC_OK + "[grid]\nmass_factor = [1.0, -1.0]\n", "> 0"),
    Case("sweep {spec} --db {dir}/s.db", "wind_speed_m_s", SPEC_OK + "[grid]\nwind_speed_m_s = [\"x\"]\n", "≥ 0"),
    *[Case("sweep {spec} --db {dir}/s.db", "random.draws", SPEC_OK + f"[random]\ndraws = {v}\n",
           "an integer ≥ 0") for v in ('"many"', "-5", "1.5")],
    Case("sweep {spec} --db {dir}/s.db", "[random]", SPEC_OK + "random = 3\n", "a table"),
    Case("sweep {spec} --db {dir}/s.db", "random parameter", SPEC_OK + "[random.params]\nmass_factor = [2.0, 1.0]\n",
         "[low, high]"),
    Case("sweep {spec} --db {dir}/s.db", "sweep task", SPEC_OK.replace('["circle"]', '["nope"]'), "a listed task"),
    Case("sweep {spec} --db {dir}/s.db", "sweep controller", SPEC_OK.replace('["rampc"]', '["nope"]'),
         "a listed controller"),
    Case("sweep {spec} --db {dir}/s.db", "name", SPEC_OK.replace('name = "t"\n', ""), "a name"),
    Case("sweep {spec} --db {dir}/s.db", "unknown key", SPEC_OK + "bogus = 1\n", "only the listed keys"),
    Case("sweep {spec} --db {dir}/s.db", "runs", SPEC_OK + "[grid]\n" + "".join(
        f'"plant.p{i}" = [{", ".join(str(j) for j in range(10))}]\n' for i in range(10)), "a smaller grid"),
    Case("sweep {spec} --db {dir}/s.db", "[base]", SPEC_OK + "[base.mpc]\nhorizon = 0\n", "a valid scenario"),
    Case("sweep-report {notdb}", "db", fix="a database written by rampc sweep"),
    *[Case(f"authority --mass-scale {v}", "--mass-scale", fix="a number in [1, 3]") for v in ("0.5", "abc", "nan")],
    Case("authority --mass-scale 2.5", "mass", fix="a lighter payload: the vehicle cannot carry it",
         in_work="run_authority"),
    Case("authority --seeds 0", "--seeds", fix="an integer ≥ 1"),
    Case("authority --plant rotorpy", "plant", fix="the project's quadrotor (the study derives its envelope from "
         "[plant])", in_work="run_authority"),
    Case("track --config {cfg}", "envelope", "[envelope]\nenabled = true\n",
         "state envelope.adaptive_share: the worst case over Θ × Ξ uses up the vehicle's envelope",
         in_work="characterize"),
    Case("analyze --config {cfg}", "envelope.torque_reserve", "[envelope]\ntorque_reserve = 1.5\n", "in [0, 1)"),
    Case("analyze --config {cfg}", "envelope.adaptive_share", "[envelope]\nadaptive_share = [1.0]\n",
         "empty, or 3 numbers ≥ 0"),
    Case("sweep-report {dir}", "db", fix="a file, not a folder"),
    Case("sweep-report {dir}/missing.db", "db", fix="an existing database"),
    Case("sweep-report {emptyfile}", "db", fix="a database written by rampc sweep"),
]


def markdown() -> str:
    """One row per distinct (command, parameter) of the table: what the message names and what to do."""
    rows = ["| input | the one-line message names | what to do |", "|---|---|---|"]
    seen = set()
    for c in CASES:
        if c.toml and "{cfg}" in c.cmd:
            what = "config: " + " ".join(c.toml.strip().splitlines())
        elif c.toml:
            what = "sweep spec: " + " ".join(c.toml.strip().splitlines()[4:] or ["(valid)"]) + f" + {c.cmd}"
        else:
            what = c.cmd
        what = what.replace("{spec} ", "").replace("{", "<").replace("}", ">")
        key = (c.names, c.fix, c.cmd.split(" ")[0])
        if key in seen:
            continue
        seen.add(key)
        what = what if len(what) <= 70 else what[:67] + "..."
        rows.append(f"| {what.replace('|', '/')} | {c.names} | {c.fix} |")
    return "\n".join(rows)


if __name__ == "__main__":
    sys.stdout.write(markdown() + "\n")
