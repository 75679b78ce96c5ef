"""Write the built-in routes of this folder, so that they are reproducible.

    python routes/make_synthetic_routes.py        # rewrites the CSV files here

- ``flat_track.csv``: 20 km of level road at 100 m, no speed limits.
- ``hilly_road.csv``: 60 km of rolling hills, a sum of three sinusoids (formula below),
  a 100 km/h limit with a 60 km/h "town" from 20 km to 23 km.
- ``grand_prix_circuit.csv``: a 5.0 km closed circuit for laps (Formula Sun Grand Prix
  style), 8 m of rise and fall over the lap (a sinusoid), no speed limits.
- ``asc_stage.csv`` and ``asc_loop.csv``: an American Solar Challenge style stage, 300 km
  of rolling road with a 3 km town at 60 km/h, and a 40 km loop that leaves and rejoins
  it at the 150 km checkpoint (synthetic: sinusoids, no survey data).
- ``wsc_stuart_highway.csv``: the World Solar Challenge route Darwin -> Adelaide from
  public facts (control-stop distances, town coordinates, approximate elevations).

Nothing here is taken from any survey file; the sources are cited next to the numbers.
"""

from __future__ import annotations

import math
from pathlib import Path

import pyproj

HERE = Path(__file__).resolve().parent
GEOD = pyproj.Geod(ellps="WGS84")

# --------------------------------------------------------------------------------------
# Hilly road: z(x) = Z0 + sum_i A_i sin(2 pi x / L_i + phi_i), x in metres.
# --------------------------------------------------------------------------------------
HILLY_LENGTH_M = 60_000.0
HILLY_STEP_M = 50.0
HILLY_BASE_M = 150.0
HILLY_WAVES = ((36.0, 12_000.0, 0.0), (14.0, 4_000.0, 0.7), (4.5, 1_500.0, 2.1))  # (A [m], L [m], phi [rad])
HILLY_TOWN_M = (20_000.0, 23_000.0)
HILLY_LIMITS_KPH = (100.0, 60.0)  # open road, town


def hilly_elevation(x: float) -> float:
    """Elevation of the synthetic hilly road at distance ``x`` [m] -> [m]."""
    return HILLY_BASE_M + sum(a * math.sin(2.0 * math.pi * x / length + phase)
                              for a, length, phase in HILLY_WAVES)


def hilly_grade(x: float) -> float:
    """Exact grade dz/dx of the synthetic hilly road at ``x`` [m] -> [-]."""
    return sum(a * 2.0 * math.pi / length * math.cos(2.0 * math.pi * x / length + phase)
               for a, length, phase in HILLY_WAVES)


def write_flat_track() -> None:
    lines = [
        "# Flat test track: 20 km of level road at 100 m elevation, no speed limits.",
        "# Synthetic (routes/make_synthetic_routes.py); a straight line in distance only, no coordinates.",
        "# planner: smoothing_m = 0",
        "distance_km,elevation_m",
    ]
    lines += [f"{km:.1f},100.0" for km in range(0, 21)]
    (HERE / "flat_track.csv").write_text("\n".join(lines) + "\n")


#: The circuit: its lap [m], point spacing [m] and the amplitude of its rise and fall [m].
CIRCUIT_LAP_M, CIRCUIT_STEP_M, CIRCUIT_RISE_M = 5000.0, 50.0, 4.0


def write_grand_prix_circuit() -> None:
    count = int(round(CIRCUIT_LAP_M / CIRCUIT_STEP_M))
    lines = [
        "# Grand prix circuit: a 5.0 km lap for races of laps, 4 m above and below 220 m, no speed limits.",
        "# Synthetic (routes/make_synthetic_routes.py); its end is its start (route.loop = true repeats it).",
        "# planner: smoothing_m = 0",
        "distance_m,elevation_m",
    ]
    for i in range(count + 1):
        x = i * CIRCUIT_STEP_M
        lines.append(f"{x:.1f},{220.0 + CIRCUIT_RISE_M * math.sin(2.0 * math.pi * x / CIRCUIT_LAP_M):.3f}")
    (HERE / "grand_prix_circuit.csv").write_text("\n".join(lines) + "\n")


def write_hilly_road() -> None:
    count = int(round(HILLY_LENGTH_M / HILLY_STEP_M))
    xs = [i * HILLY_STEP_M for i in range(count + 1)]
    fine = [i * 1.0 for i in range(int(HILLY_LENGTH_M) + 1)]
    max_grade = max(abs(hilly_grade(x)) for x in fine)
    terms = " + ".join(f"{a:g} sin(2 pi x / {length:g} + {phase:g})" for a, length, phase in HILLY_WAVES)
    lines = [
        "# Hilly road: 60 km of rolling hills (grades up to about 6 %) with a 60 km/h town from 20 km to 23 km.",
        f"# Synthetic (routes/make_synthetic_routes.py): elevation_m = {HILLY_BASE_M:g} + {terms}, x in metres.",
        f"# Sampled every {HILLY_STEP_M:g} m; largest |grade| of the formula {100.0 * max_grade:.2f} %.",
        f"# Speed limit {HILLY_LIMITS_KPH[0]:g} km/h, {HILLY_LIMITS_KPH[1]:g} km/h from "
        f"{HILLY_TOWN_M[0] / 1000:g} km to {HILLY_TOWN_M[1] / 1000:g} km; an empty cell keeps the previous limit.",
        "# planner: smoothing_m = 0",
        "distance_km,elevation_m,speed_limit_kph",
    ]
    for x in xs:
        if x == 0.0 or x == HILLY_TOWN_M[1]:
            limit = f"{HILLY_LIMITS_KPH[0]:g}"
        elif x == HILLY_TOWN_M[0]:
            limit = f"{HILLY_LIMITS_KPH[1]:g}"
        else:
            limit = ""
        lines.append(f"{x / 1000.0:.3f},{hilly_elevation(x):.3f},{limit}")
    (HERE / "hilly_road.csv").write_text("\n".join(lines) + "\n")


# --------------------------------------------------------------------------------------
# World Solar Challenge, Darwin -> Adelaide along the Stuart Highway.
# --------------------------------------------------------------------------------------
# Control-stop road distances from Darwin [km], as published by the event for recent
# editions (Bridgestone World Solar Challenge route information; also listed in the
# project's shared route README).
CONTROL_STOPS_KM = {
    "Darwin": 0.0,
    "Katherine": 322.0,
    "Daly Waters": 588.0,
    "Tennant Creek": 987.0,
    "Barrow Creek": 1209.0,
    "Alice Springs": 1495.0,
    "Kulgera": 1769.0,
    "Coober Pedy": 2182.0,
    "Glendambo": 2436.0,
    "Port Augusta": 2722.0,
    "Adelaide": 3022.0,
}

# Town centres along the highway, north to south: (name, latitude [deg], longitude [deg],
# approximate elevation [m]).  Coordinates are those of the town centres in public
# gazetteers / encyclopaedia infoboxes, rounded; elevations are approximate to tens of
# metres (gazetteer infoboxes, e.g. Kulgera 509 m; travellers' GPS notes, e.g. Renner
# Springs 272 m, Marla 324 m and the NT/SA border 512 m, travelling-australia.info
# journals 2009 and 2013; the others general gazetteer knowledge, not surveyed).
# The NT/SA border is the 26th parallel south, about 21 km south of Kulgera.
TOWNS = (
    ("Darwin", -12.4634, 130.8456, 30.0),
    ("Adelaide River", -13.2375, 131.1050, 50.0),
    ("Pine Creek", -13.8231, 131.8350, 200.0),
    ("Katherine", -14.4650, 132.2636, 110.0),
    ("Mataranka", -14.9236, 133.0653, 130.0),
    ("Larrimah", -15.5750, 133.2153, 200.0),
    ("Daly Waters", -16.2544, 133.3686, 210.0),
    ("Elliott", -17.5514, 133.5408, 220.0),
    ("Renner Springs", -18.3125, 133.7986, 272.0),
    ("Tennant Creek", -19.6481, 134.1906, 375.0),
    ("Wauchope", -20.6403, 134.2264, 360.0),
    ("Barrow Creek", -21.5319, 133.8889, 450.0),
    ("Ti Tree", -22.1333, 133.4167, 550.0),
    ("Aileron", -22.6436, 133.3453, 640.0),
    ("Alice Springs", -23.6980, 133.8807, 580.0),
    ("Erldunda", -25.1992, 133.2018, 380.0),
    ("Kulgera", -25.8408, 133.3006, 509.0),
    ("NT/SA border", -26.0000, 133.2083, 512.0),
    ("Marla", -27.3003, 133.6222, 324.0),
    ("Cadney Park", -27.9064, 134.0647, 280.0),
    ("Coober Pedy", -29.0135, 134.7544, 215.0),
    ("Glendambo", -30.9703, 135.7497, 150.0),
    ("Pimba", -31.2556, 136.8017, 150.0),
    ("Port Augusta", -32.4925, 137.7858, 10.0),
    ("Adelaide", -34.9285, 138.6007, 50.0),
)
# Open-road limits, kept simple: 130 km/h on the Stuart Highway in the Northern Territory,
# 110 km/h (South Australia's highest signed limit, posted on its Stuart Highway) from the
# NT/SA border on.
NT_LIMIT_KPH = 130.0
SA_LIMIT_KPH = 110.0
BORDER = "NT/SA border"


def _geodesic_m(a, b) -> float:
    _, _, distance = GEOD.inv(a[2], a[1], b[2], b[1])
    return distance


def wsc_town_distances_km() -> list[float]:
    """Road distance of every town: control stops as published, the others interpolated
    between the bracketing stops in proportion to the geodesic distance along the towns."""
    distances = [None] * len(TOWNS)
    stops = [i for i, town in enumerate(TOWNS) if town[0] in CONTROL_STOPS_KM]
    for start, end in zip(stops[:-1], stops[1:]):
        chain = [0.0]
        for i in range(start, end):
            chain.append(chain[-1] + _geodesic_m(TOWNS[i], TOWNS[i + 1]))
        d0 = CONTROL_STOPS_KM[TOWNS[start][0]]
        d1 = CONTROL_STOPS_KM[TOWNS[end][0]]
        for k, i in enumerate(range(start, end + 1)):
            distances[i] = d0 + (d1 - d0) * chain[k] / chain[-1]
    return distances


def write_wsc_stuart_highway() -> None:
    distances = wsc_town_distances_km()
    lines = [
        "# World Solar Challenge route Darwin -> Adelaide (3,022 km) along the Stuart Highway, town by town, from public facts.",
        "# Control stops at the event's published distances: Darwin 0, Katherine 322, Daly Waters 588, Tennant Creek 987,",
        "#   Barrow Creek 1209, Alice Springs 1495, Kulgera 1769, Coober Pedy 2182, Glendambo 2436, Port Augusta 2722, Adelaide 3022 km.",
        "# Other towns: distance interpolated between the bracketing control stops in proportion to the geodesic",
        "#   distance along the towns (WGS84): an approximation of the road distance, good to about 10 km.",
        "# Coordinates: town centres from public gazetteers, rounded; the road between towns is NOT its real line.",
        "# Elevations: approximate to tens of metres (gazetteer infoboxes, travellers' GPS notes), linear between towns:",
        "#   the real road's hills (e.g. the MacDonnell Ranges near Alice Springs) are not in this file.",
        f"# Speed limit {NT_LIMIT_KPH:g} km/h in the Northern Territory, {SA_LIMIT_KPH:g} km/h from the NT/SA border",
        "#   (26 deg S, south of Kulgera); town speed zones are not modelled.  Written by routes/make_synthetic_routes.py.",
        "distance_km,latitude_deg,longitude_deg,elevation_m,speed_limit_kph,name",
    ]
    for (name, lat, lon, elevation), km in zip(TOWNS, distances):
        if name == TOWNS[0][0]:
            limit = f"{NT_LIMIT_KPH:g}"
        elif name == BORDER:
            limit = f"{SA_LIMIT_KPH:g}"
        else:
            limit = ""
        lines.append(f"{km:.1f},{lat:.4f},{lon:.4f},{elevation:.0f},{limit},{name}")
    (HERE / "wsc_stuart_highway.csv").write_text("\n".join(lines) + "\n")


#: The stage: length, point spacing, town [m]; the loop: length [m]; rolling hills of each
#: as (amplitude [m], wavelength [m], phase [rad]).
STAGE_LENGTH_M, STAGE_STEP_M, STAGE_TOWN_M = 300_000.0, 200.0, (98_000.0, 101_000.0)
STAGE_WAVES = ((25.0, 30_000.0, 0.3), (8.0, 7_000.0, 1.1))
LOOP_LENGTH_M, LOOP_WAVES = 40_000.0, ((12.0, 20_000.0, 0.0),)


def _rolling(x: float, base: float, waves) -> float:
    return base + sum(a * math.sin(2.0 * math.pi * x / length + phase) for a, length, phase in waves)


def _write_distance_profile(name: str, comments: list[str], length_m: float, elevation_of, limit_of) -> None:
    """A CSV of distance, elevation and limit every STAGE_STEP_M over ``length_m`` [m]."""
    lines = [*comments, "# planner: smoothing_m = 0", "distance_m,elevation_m,speed_limit_kph"]
    for i in range(int(round(length_m / STAGE_STEP_M)) + 1):
        x = i * STAGE_STEP_M
        lines.append(f"{x:.1f},{elevation_of(x):.3f},{limit_of(x)}")
    (HERE / name).write_text("\n".join(lines) + "\n")


def write_asc_stage() -> None:
    _write_distance_profile(
        "asc_stage.csv",
        ["# American Solar Challenge style stage: 300 km of rolling road, 90 km/h with a 60 km/h town",
         "# from 98 to 101 km. Synthetic (routes/make_synthetic_routes.py); distance only, no coordinates."],
        STAGE_LENGTH_M, lambda x: _rolling(x, 300.0, STAGE_WAVES),
        lambda x: 60 if STAGE_TOWN_M[0] <= x < STAGE_TOWN_M[1] else 90,
    )
    # the loop starts and ends at the stage's height at its 150 km checkpoint
    start = _rolling(150_000.0, 300.0, STAGE_WAVES)
    _write_distance_profile(
        "asc_loop.csv",
        ["# A 40 km optional loop of the stage, leaving and rejoining it at 150 km; 12 m of rise and fall.",
         "# Synthetic (routes/make_synthetic_routes.py); distance only, no coordinates."],
        LOOP_LENGTH_M, lambda x: _rolling(x, start, LOOP_WAVES), lambda x: 90,
    )


def main() -> None:
    write_flat_track()
    write_asc_stage()
    write_hilly_road()
    write_grand_prix_circuit()
    write_wsc_stuart_highway()


if __name__ == "__main__":
    main()
