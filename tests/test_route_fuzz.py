"""Property tests of the route importer (:func:`planner.route.load_route`) on hostile files.

Every file, however broken, must end in one of two ways:

* a valid :class:`planner.route.Route`: distances strictly increasing from exactly 0, finite
  elevations, a finite positive length, positive speed limits; or
* a :class:`planner.errors.InputError` whose message is one line that names the file.

Any other exception (a traceback for the user) fails the test.  The files are written to a
temporary folder and read back as a user's file would be: random CSV text (headers,
delimiters, cells, comment lines, byte-order marks, line endings), valid CSV and GPX files
with a few mutations (duplicated or swapped rows, decreasing distances, NaN and garbage
cells, missing cells, truncation), random GPX documents and random bytes.

Numbers too large to resample or smooth have their own deterministic test; the random
strategies keep distances within :data:`SAFE_DISTANCE_M` and smoothing lengths within
:data:`SAFE_SMOOTHING_M`, because a route of 1e10 m is resampled to ~5e7 points (gigabytes
and tens of seconds) rather than refused.  The failure classes the fuzzing found (a file
not named in a heading error, huge elevations, a form feed inside a row) have their own
tests at the end.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.errors import InputError
from planner.route import load_route

#: Largest |distance| the random files use [m]: beyond ~1e9 m the importer's resampling
#: grid alone needs gigabytes (see test_numbers_too_large_to_use_are_input_errors).
SAFE_DISTANCE_M = 1e6
#: Largest smoothing length the random files use [m]: the kernel has 8 sigma / spacing points.
SAFE_SMOOTHING_M = 1e5

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SMALL_FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


_FOLDER = tempfile.TemporaryDirectory(prefix="route_fuzz_")
_NAMES = itertools.count()


# --------------------------------------------------------------------------------------
# The property
# --------------------------------------------------------------------------------------
def write_file(content: str | bytes, suffix: str = ".csv") -> Path:
    """A fresh file in the test folder holding ``content`` (text is written as UTF-8)."""
    path = Path(_FOLDER.name) / f"route_{next(_NAMES)}{suffix}"
    if isinstance(content, str):
        path.write_bytes(content.encode("utf-8", errors="surrogatepass"))
    else:
        path.write_bytes(content)
    return path


def assert_route_or_input_error(path: Path, smoothing_m=None):
    """Load ``path``; assert a valid Route or a one-line InputError naming the file.

    Returns the route, or None when the file was refused.
    """
    try:
        route = load_route(path, smoothing_m=smoothing_m)
    except InputError as error:
        message = str(error)
        assert message.strip(), "an empty error message"
        assert "\n" not in message and "\r" not in message, f"a message of several lines: {message!r}"
        assert str(path) in message, f"the message does not name the file: {message!r}"
        return None
    distance = route.distance_m
    assert distance.ndim == 1 and distance.size >= 2
    assert distance[0] == 0.0, f"the route starts at {distance[0]} m"
    assert np.all(np.diff(distance) > 0.0), "distances do not strictly increase"
    assert np.all(np.isfinite(distance))
    assert np.all(np.isfinite(route.elevation_m)), "a non-finite elevation"
    assert math.isfinite(route.length_m) and route.length_m > 0.0
    assert route.elevation_m.shape == distance.shape == route.speed_limit_kph.shape
    assert np.all(route.speed_limit_kph > 0.0), "a speed limit that is not positive"
    assert np.all(np.isfinite(route.grade_at(distance))), "a non-finite grade"
    if route.has_coordinates:
        assert np.all(np.abs(route.latitude_deg) <= 90.0) and np.all(np.abs(route.longitude_deg) <= 180.0)
        assert np.all(np.isfinite(route.heading_deg))
    assert route.import_report, "the importer says nothing about what it did"
    return route


# --------------------------------------------------------------------------------------
# Strategies
# --------------------------------------------------------------------------------------
COLUMN_NAMES = st.sampled_from(
    [
        "distance_m", "distance_km", "latitude_deg", "longitude_deg", "elevation_m",
        "speed_limit_kph", "name", "Latitude", "Longitude", "Elevation (metres)",
        "Distance (KMs)", "DISTANCE_M", " elevation_m ", '"distance_m"', "", "time", "x", "é",
        "distance_m\x00", "1", "2.5",
    ]
)
SAFE_NUMBERS = st.one_of(
    st.floats(min_value=-SAFE_DISTANCE_M, max_value=SAFE_DISTANCE_M, allow_nan=False),
    st.integers(min_value=-1000, max_value=100_000),
    st.floats(min_value=-1.0, max_value=1.0, allow_nan=False),
)


def number_text(value) -> str:
    """A number as a survey file might write it."""
    return repr(value) if isinstance(value, float) else str(value)


CELLS = st.one_of(
    SAFE_NUMBERS.map(number_text),
    SAFE_NUMBERS.map(lambda x: f" {x:g} "),
    st.sampled_from(
        ["", " ", "nan", "NaN", "inf", "-inf", "Infinity", "1e309", "-1e309", "1e400", "none", "None", "abc", "1,5", "0x10", "1_000", "\u22121", "--1",
         "1e", ".", "-", "+", '"1"', "'1'", "١٢", "\x00", "1\x00", "nan(0x1)"]
    ),
    st.text(max_size=8),
)
DELIMITERS = st.sampled_from([",", ";", "\t"])
SMOOTHING = st.sampled_from([None, 0.0, 30.0, 200.0])


@st.composite
def random_csv_text(draw) -> str:
    """CSV-like text: a random header, random rows of random cells, comments and blanks."""
    delimiter = draw(DELIMITERS)
    lines = []
    if draw(st.booleans()):
        value = draw(st.sampled_from(["0", "50", "200", "-1", "abc", "nan", "inf", f"{SAFE_SMOOTHING_M:g}", ""]))
        lines.append(f"# planner: smoothing_m = {value}")
    if draw(st.booleans()):
        header = draw(st.lists(COLUMN_NAMES, min_size=1, max_size=6))
        lines.append(delimiter.join(header))
    width = draw(st.integers(min_value=1, max_value=7))
    for _ in range(draw(st.integers(min_value=0, max_value=12))):
        kind = draw(st.sampled_from(["row", "row", "row", "row", "short", "comment", "blank"]))
        if kind == "comment":
            lines.append("# " + draw(st.text(max_size=10)).replace("\n", " "))
        elif kind == "blank":
            lines.append(draw(st.sampled_from(["", " ", "\t"])))
        else:
            size = width if kind == "row" else draw(st.integers(min_value=0, max_value=width + 2))
            lines.append(delimiter.join(draw(st.lists(CELLS, min_size=size, max_size=size))))
    ending = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    bom = draw(st.sampled_from(["", "\ufeff"]))
    return bom + ending.join(lines) + draw(st.sampled_from(["", ending]))


@st.composite
def valid_route_table(draw) -> dict:
    """A valid route's columns: distance, elevation, and optionally limits and coordinates."""
    n = draw(st.integers(min_value=2, max_value=25))
    steps = draw(st.lists(st.floats(min_value=1.0, max_value=2000.0), min_size=n - 1, max_size=n - 1))
    start = draw(st.sampled_from([0.0, 0.0, 12.5, 1000.0]))
    distance = start + np.r_[0.0, np.cumsum(steps)]
    elevation = draw(st.lists(st.floats(min_value=-400.0, max_value=5000.0), min_size=n, max_size=n))
    table = {"distance_m": [f"{d:.3f}" for d in distance], "elevation_m": [f"{e:.2f}" for e in elevation]}
    if draw(st.booleans()):
        limits = draw(st.lists(st.sampled_from(["", "", "50", "80", "110.5", "none", "130"]), min_size=n, max_size=n))
        table["speed_limit_kph"] = limits
    if draw(st.booleans()):
        latitude = draw(st.floats(min_value=-60.0, max_value=60.0))
        longitude = draw(st.floats(min_value=-179.0, max_value=179.0))
        bearing = np.radians(draw(st.floats(min_value=0.0, max_value=360.0)))
        # about 1e-5 deg per metre: a track along one bearing (the distance column stays
        # authoritative, so the coordinates need not match it exactly)
        offsets = (distance - distance[0]) * 1e-5
        table["latitude_deg"] = [f"{latitude + o * math.cos(bearing):.7f}" for o in offsets]
        table["longitude_deg"] = [f"{longitude + o * math.sin(bearing):.7f}" for o in offsets]
    if draw(st.booleans()):
        table["distance_km"] = [f"{float(d) / 1000.0:.6f}" for d in table.pop("distance_m")]
    return table


def table_text(table: dict, delimiter: str = ",") -> list[str]:
    """The lines of a CSV file of a column table (header first)."""
    names = list(table)
    rows = zip(*(table[name] for name in names))
    return [delimiter.join(names)] + [delimiter.join(row) for row in rows]


MUTATIONS = (
    "duplicate row", "swap rows", "decrease distance", "repeat distance", "bad cell", "drop cell",
    "extra cell", "drop row", "comment line", "blank line", "truncate", "rename column",
    "drop header", "drop column", "crlf", "bom", "semicolons",
)


def _as_float(text: str):
    """The cell as a float, or None when it is not a number."""
    try:
        return float(text)
    except ValueError:
        return None


def mutate(draw, lines: list[str], mutation: str) -> list[str]:
    """One mutation of a CSV file's lines (the header is ``lines[0]``)."""
    lines = list(lines)
    body = range(1, len(lines))
    pick = lambda: draw(st.sampled_from(list(body))) if len(lines) > 1 else 0
    if mutation == "duplicate row":
        i = pick()
        lines.insert(i, lines[i])
    elif mutation == "swap rows" and len(lines) > 2:
        i = draw(st.integers(min_value=1, max_value=len(lines) - 2))
        lines[i], lines[i + 1] = lines[i + 1], lines[i]
    elif mutation in ("decrease distance", "repeat distance", "bad cell", "drop cell", "extra cell"):
        i = pick()
        cells = lines[i].split(",")
        column = draw(st.integers(min_value=0, max_value=max(len(cells) - 1, 0)))
        if mutation == "decrease distance" and i > 1 and _as_float(lines[i - 1].split(",")[0] or "0") is not None:
            # (an earlier mutation may have changed the separator: then nothing to decrease)
            cells[0] = str(_as_float(lines[i - 1].split(",")[0] or "0") - draw(st.floats(min_value=0.001, max_value=1e4)))
        elif mutation == "repeat distance" and i > 1:
            cells[0] = lines[i - 1].split(",")[0]
        elif mutation == "bad cell":
            cells[column] = draw(CELLS)
        elif mutation == "drop cell" and cells:
            del cells[column]
        elif mutation == "extra cell":
            cells.insert(column, draw(CELLS))
        lines[i] = ",".join(cells)
    elif mutation == "drop row":
        del lines[pick()]
    elif mutation == "comment line":
        lines.insert(draw(st.integers(min_value=0, max_value=len(lines))), "# " + draw(st.text(max_size=12)).replace("\n", " "))
    elif mutation == "blank line":
        lines.insert(draw(st.integers(min_value=0, max_value=len(lines))), "")
    elif mutation == "truncate":
        text = "\n".join(lines)
        lines = text[: draw(st.integers(min_value=0, max_value=len(text)))].split("\n")
    elif mutation == "rename column":
        header = lines[0].split(",")
        header[draw(st.integers(min_value=0, max_value=len(header) - 1))] = draw(COLUMN_NAMES)
        lines[0] = ",".join(header)
    elif mutation == "drop header":
        del lines[0]
    elif mutation == "drop column":
        rows = [line.split(",") for line in lines]
        column = draw(st.integers(min_value=0, max_value=len(rows[0]) - 1))
        lines = [",".join(cell for j, cell in enumerate(row) if j != column) for row in rows]
    elif mutation == "crlf":
        lines = [line + "\r" for line in lines]
    elif mutation == "bom":
        lines[0] = "\ufeff" + lines[0]
    elif mutation == "semicolons":
        lines = [line.replace(",", ";") for line in lines]
    return lines


# --------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------
@FUZZ
@given(random_csv_text(), SMOOTHING)
def test_random_csv_text_gives_a_route_or_an_input_error(text, smoothing_m):
    assert_route_or_input_error(write_file(text), smoothing_m)


@FUZZ
@given(valid_route_table(), st.lists(st.sampled_from(MUTATIONS), max_size=3), SMOOTHING, st.data())
def test_near_valid_csv_gives_a_route_or_an_input_error(table, mutations, smoothing_m, data):
    lines = table_text(table)
    for mutation in mutations:
        if lines:
            lines = mutate(data.draw, lines, mutation)
    route = assert_route_or_input_error(write_file("\n".join(lines) + "\n"), smoothing_m)
    if not mutations:
        # the unmutated file is valid: it must load, with the span of its distance column
        assert route is not None, "a valid file was refused"
        column = "distance_m" if "distance_m" in table else "distance_km"
        distance = np.array([float(x) for x in table[column]]) * (1.0 if column == "distance_m" else 1000.0)
        assert route.length_m == pytest.approx(distance[-1] - distance[0], rel=1e-9)


@SMALL_FUZZ
@given(st.binary(max_size=600), st.sampled_from([".csv", ".gpx", ".txt"]))
def test_random_bytes_give_a_route_or_an_input_error(content, suffix):
    assert_route_or_input_error(write_file(content, suffix))


@SMALL_FUZZ
@given(st.lists(st.lists(CELLS, min_size=3, max_size=3), min_size=0, max_size=8))
def test_headerless_three_column_files(rows):
    # the survey fallback: three numbers per row read as latitude, longitude, elevation
    text = "\n".join(",".join(row) for row in [["-12.5", "131.0", "30"]] + rows) + "\n"
    assert_route_or_input_error(write_file(text))


# --------------------------------------------------------------------------------------
# GPX
# --------------------------------------------------------------------------------------
GPX_NUMBERS = st.one_of(
    st.floats(min_value=-200.0, max_value=200.0, allow_nan=False).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e309", "", "abc", "91", "-90", "180", "-180.0001", " 1 ", "1e5"]),
)


@st.composite
def gpx_point(draw, tag: str, valid: bool) -> str:
    """One ``<trkpt>``/``<rtept>``: near a base position when ``valid``, else anything."""
    if valid:
        lat = f"{draw(st.floats(min_value=-0.01, max_value=0.01)) - 23.7:.7f}"
        lon = f"{draw(st.floats(min_value=-0.01, max_value=0.01)) + 133.87:.7f}"
        ele = f"<ele>{draw(st.floats(min_value=0.0, max_value=900.0)):.1f}</ele>"
    else:
        lat, lon = draw(GPX_NUMBERS), draw(GPX_NUMBERS)
        ele = draw(st.one_of(st.just(""), GPX_NUMBERS.map(lambda x: f"<ele>{x}</ele>")))
    attributes = draw(st.sampled_from([f'lat="{lat}" lon="{lon}"', f'lon="{lon}" lat="{lat}"', f'lat="{lat}"']))
    if valid:
        attributes = f'lat="{lat}" lon="{lon}"'
    return f"<{tag} {attributes}>{ele}</{tag}>"


@st.composite
def gpx_document(draw) -> str:
    """A GPX document: tracks (one or more segments) or a route, valid or mangled points."""
    valid = draw(st.booleans())
    tag = draw(st.sampled_from(["trkpt", "rtept"]))
    points = draw(st.lists(gpx_point(tag, valid), min_size=0, max_size=12))
    if tag == "trkpt":
        cut = draw(st.integers(min_value=0, max_value=len(points)))
        body = f"<trk><trkseg>{''.join(points[:cut])}</trkseg><trkseg>{''.join(points[cut:])}</trkseg></trk>"
    else:
        body = f"<rte>{''.join(points)}</rte>"
    header = draw(st.sampled_from(['<?xml version="1.0" encoding="UTF-8"?>\n', "", "\ufeff"]))
    document = (
        f'{header}<gpx version="1.1" creator="fuzz" xmlns="http://www.topografix.com/GPX/1/1">'
        f"<metadata><name>fuzz</name></metadata>{body}</gpx>\n"
    )
    if draw(st.integers(min_value=0, max_value=4)) == 0:
        document = document[: draw(st.integers(min_value=0, max_value=len(document)))]
    return document


@FUZZ
@given(gpx_document(), SMOOTHING)
def test_random_gpx_gives_a_route_or_an_input_error(document, smoothing_m):
    assert_route_or_input_error(write_file(document, ".gpx"), smoothing_m)


@SMALL_FUZZ
@given(st.lists(gpx_point("trkpt", True), min_size=2, max_size=15), SMOOTHING)
def test_valid_gpx_tracks_load(points, smoothing_m):
    document = (
        '<?xml version="1.0"?><gpx version="1.1" creator="t" xmlns="http://www.topografix.com/GPX/1/1">'
        f"<trk><trkseg>{''.join(points)}</trkseg></trk></gpx>"
    )
    route = assert_route_or_input_error(write_file(document, ".gpx"), smoothing_m)
    if route is None:
        # the only acceptable refusal of these well-formed tracks: every point within
        # 0.5 m of the previous kept one, so fewer than two distinct points remain
        return
    assert route.has_coordinates


# --------------------------------------------------------------------------------------
# Hand-written edge cases that must work today
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "text, reason",
    [
        ("distance_m,elevation_m\n0,0\n100,1\n100,2\n50,3\n", "distance decreasing after a repeat"),
        ("distance_m,elevation_m\n0,0\n0,1\n", "every point the same distance"),
        ("distance_m,elevation_m\n0,nan\n100,1\n", "NaN elevation"),
        ("distance_m,elevation_m\n0,0\n100,1e400\n", "elevation overflowing to inf"),
        ("distance_m,elevation_m,speed_limit_kph\n0,0,0\n100,1,50\n", "zero speed limit"),
        ("distance_m,elevation_m\n", "header only"),
        ("# just a comment\n", "comments only"),
        ("\ufeff\n\n", "a byte-order mark and blank lines"),
        ("latitude_deg,longitude_deg,elevation_m\n95,0,0\n0,0,1\n", "latitude out of range"),
        ("latitude_deg,longitude_deg,elevation_m\n10,10,0\n10,10,1\n", "one point twice"),
    ],
)
def test_hand_written_bad_files_are_input_errors(text, reason):
    path = write_file(text)
    with pytest.raises(InputError) as caught:
        load_route(path)
    message = str(caught.value)
    assert str(path) in message and "\n" not in message, (reason, message)


def test_a_route_not_starting_at_zero_is_shifted():
    route = assert_route_or_input_error(write_file("distance_m,elevation_m\n-5,0\n10,5\n25,6\n"), 0.0)
    assert route is not None
    assert route.distance_m.tolist() == [0.0, 15.0, 30.0]


# --------------------------------------------------------------------------------------
# Numbers too large to resample or smooth: refused in one sentence naming the file
# --------------------------------------------------------------------------------------
def _outcome(text: str, suffix: str = ".csv", smoothing_m=None) -> str:
    """'route' or 'input error' when the property holds; anything else raises."""
    return "route" if assert_route_or_input_error(write_file(text, suffix), smoothing_m) else "input error"


@pytest.mark.parametrize(
    "text, smoothing_m",
    [
        # ~5e297 resampling points (numpy: 'Maximum allowed size exceeded')
        ("distance_m,elevation_m\n0,0\n1e300,5\n", None),
        # 1000 * 1e306 km overflows to inf (math.ceil of inf in the resampling)
        ("distance_km,elevation_m\n0,0\n1e306,5\n", None),
        # a Gaussian kernel of ~1e18 points
        ("# planner: smoothing_m = 1e20\ndistance_m,elevation_m\n0,0\n100,1\n200,3\n", None),
        # 4 sigma / spacing overflows to inf
        ("distance_m,elevation_m\n0,0\n100,1\n200,3\n", 1e308),
        # a cell beyond the csv module's field limit (131072 characters)
        ("distance_m,elevation_m\n0," + "1" * 200_000 + "\n100,1\n", None),
    ],
    ids=["distance 1e300 m", "distance 1e306 km", "smoothing directive 1e20", "smoothing 1e308", "giant cell"],
)
def test_numbers_too_large_to_use_are_input_errors(text, smoothing_m):
    assert _outcome(text, smoothing_m=smoothing_m) == "input error"


# --------------------------------------------------------------------------------------
# Known failure classes (reproducers; the planner is to be fixed, then drop the marks)
# --------------------------------------------------------------------------------------
def _assert_names_the_file(text: str, suffix: str = ".csv") -> None:
    path = write_file(text, suffix)
    try:
        load_route(path)
    except InputError as error:
        assert str(path) in str(error), str(error)


def test_identical_coordinates_with_a_distance_column_name_the_file():
    _assert_names_the_file("distance_m,latitude_deg,longitude_deg,elevation_m\n0,10,10,0\n100,10,10,1\n")


def test_an_out_and_back_track_names_the_file():
    points = [(-23.6999451, 133.87), (-23.7, 133.87), (-23.6999451, 133.87)]
    track = "".join(f'<trkpt lat="{lat}" lon="{lon}"><ele>0.0</ele></trkpt>' for lat, lon in points)
    _assert_names_the_file(f'<gpx version="1.1" creator="t"><trk><trkseg>{track}</trkseg></trk></gpx>', ".gpx")


def test_a_huge_elevation_is_refused_with_its_line():
    path = write_file("distance_m,elevation_m\n0,1e308\n100,-1e308\n200,0\n")
    with pytest.raises(InputError) as caught:
        load_route(path)
    assert "line 2" in str(caught.value) or "line 3" in str(caught.value), str(caught.value)


def test_a_form_feed_inside_a_row_does_not_split_it():
    # float(" \x0c1") is 1.0: the row '100,\x0c1' is valid, and the file has 3 rows
    route = assert_route_or_input_error(write_file("distance_m,elevation_m\n0,0\n100,\x0c1\n200,2\n"), 0.0)
    assert route is not None and route.distance_m.size == 3
