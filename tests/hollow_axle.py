"""The acceptance vehicle of the strength check (issue: like compared with like): the class 120
of br120.toml with a hollow axle body (d_i = 65 mm), permissible stresses 120 MPa at the wheel
seat and 166 MPa in the body (EA4T-like values, as an assessor would give them) and a required
slip safety of 1.5. Only the ``[strength]`` table differs, which is no part of a case's tree:
the rides of br120 are this vehicle's rides."""

from pathlib import Path

BR120 = Path(__file__).resolve().parents[1] / "torsim" / "config" / "data" / "br120.toml"


def write_hollow_vehicle(path: Path, seat_mpa: float = 120.0, body_mpa: float = 166.0) -> Path:
    text = BR120.read_text(encoding="utf-8")
    swaps = [
        (
            'source = "[U] typical locomotive wheel seat; replace by the axle drawing"',
            'source = "[U] typical locomotive wheel seat; replace by the axle drawing"\n'
            f'permissible_stress = {{ value = {seat_mpa}, unit = "MPa", source = "assessor" }}',
        ),
        (
            "bore = 0.0                # [U] solid\n"
            'source = "[L] drivetrain.axle_diameter of this file; [U] solid"',
            "bore = 0.065\n"
            'source = "[L] drivetrain.axle_diameter of this file; bore 65 mm (assessor)"\n'
            f'permissible_stress = {{ value = {body_mpa}, unit = "MPa", source = "assessor" }}',
        ),
        (
            "poisson_shaft = 0.28      # [L] steel\n",
            "poisson_shaft = 0.28      # [L] steel\n"
            'required_safety = { value = 1.5, unit = "-", source = "assessor" }\n',
        ),
    ]
    for old, new in swaps:
        assert old in text, old
        text = text.replace(old, new, 1)
    path.write_text(text, encoding="utf-8")
    return path
