"""Write the sample weather file of the built-in WSC route, so that it is reproducible.

    python routes/make_weather_samples.py      # rewrites routes/weather/wsc_weather.csv

``weather/wsc_weather.csv`` is a Solcast-style file (INTERFACE.md, "Weather files") for the World
Solar Challenge route (``wsc_stuart_highway.csv``, the only built-in route with
coordinates) at its 11 control-stop towns and ends, hourly (``PT1H``) from 2023-10-22
00:00 to 2023-10-28 00:00 ACST.  It is made offline, with no forecast in it:

- the sky: pvlib's clear sky (``Location.get_clearsky``: Ineichen-Perez with pvlib's
  climatological Linke turbidity, at the town's elevation in the route file), the mean
  of each hour on 5-minute samples;
- the cloud pattern: a band of cloud over the centre (Tennant Creek to Alice Springs) on
  the second afternoon, a clear-sky index for GHI of ``1 - 0.6 g`` with
  ``g = exp(-((d - 1250 km) / 250 km)^2 - ((t - 23 Oct 14:00) / 5 h)^2)``, the beam
  taking ``(1 - 0.6 g)^2`` of the clear DNI and the diffuse the rest of GHI;
- the air: ``air_temp = 27 + 8 sin(2 pi (hour - 9) / 24)`` degC, a wind of 4 m/s at 10 m
  from 135 deg (the south-easterly trades of the dry season's end, an illustration, not
  a climatology).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib

HERE = Path(__file__).resolve().parent
ROUTE = HERE / "wsc_stuart_highway.csv"
OUTPUT = HERE / "weather" / "wsc_weather.csv"
TOWNS = ("Darwin", "Katherine", "Daly Waters", "Tennant Creek", "Barrow Creek", "Alice Springs", "Kulgera",
         "Coober Pedy", "Glendambo", "Port Augusta", "Adelaide")
FIRST_END, LAST_END = "2023-10-22T01:00:00+09:30", "2023-10-28T00:00:00+09:30"
BAND_CENTRE_KM, BAND_HALF_WIDTH_KM, BAND_DEPTH = 1250.0, 250.0, 0.6
BAND_TIME, BAND_HALF_DURATION_H = pd.Timestamp("2023-10-23T14:00:00+09:30"), 5.0


def towns() -> list[dict]:
    with ROUTE.open(encoding="utf-8") as stream:
        rows = list(csv.DictReader(line for line in stream if not line.startswith("#")))
    return [row for row in rows if row["name"] in TOWNS]


def main() -> None:
    ends = pd.date_range(FIRST_END, LAST_END, freq="1h")
    samples = pd.date_range(ends[0] - pd.Timedelta("1h"), ends[-1], freq="5min")[1:] - pd.Timedelta("150s")
    rows = []
    for town in towns():
        latitude, longitude = float(town["latitude_deg"]), float(town["longitude_deg"])
        location = pvlib.location.Location(latitude, longitude, altitude=float(town["elevation_m"]))
        sky = location.get_clearsky(samples)
        cos_zenith = np.cos(np.radians(location.get_solarposition(samples)["apparent_zenith"]))
        sky["beam_horizontal"] = sky["dni"] * np.clip(cos_zenith, 0.0, None)
        sky.index = samples + pd.Timedelta("150s")
        hourly = sky.resample("1h", closed="right", label="right").mean().reindex(ends)
        distance_km = float(town["distance_km"])
        hours = np.asarray((ends - BAND_TIME) / pd.Timedelta("1h"), dtype=float)
        band = np.exp(-((distance_km - BAND_CENTRE_KM) / BAND_HALF_WIDTH_KM) ** 2 - (hours / BAND_HALF_DURATION_H) ** 2)
        index = 1.0 - BAND_DEPTH * band
        ghi = hourly["ghi"].to_numpy() * index
        dni = hourly["dni"].to_numpy() * index**2
        dhi = np.clip(ghi - hourly["beam_horizontal"].to_numpy() * index**2, 0.0, None)
        local_hour = np.asarray(ends.hour, dtype=float) + np.asarray(ends.minute, dtype=float) / 60.0
        for k, end in enumerate(ends):
            rows.append({
                "period_end": end.isoformat(), "period": "PT1H", "latitude": latitude, "longitude": longitude,
                "ghi": round(float(ghi[k]), 1), "dni": round(float(dni[k]), 1), "dhi": round(float(dhi[k]), 1),
                "air_temp": round(27.0 + 8.0 * math.sin(2.0 * math.pi * (local_hour[k] - 9.0) / 24.0), 1),
                "wind_speed_10m": 4.0, "wind_direction_10m": 135.0,
            })
    with OUTPUT.open("w", newline="", encoding="utf-8") as stream:
        stream.write("# Sample weather for routes/wsc_stuart_highway.csv, made by routes/make_weather_samples.py:\n")
        stream.write("# pvlib's clear sky times a documented cloud band; not a forecast.\n")
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {OUTPUT} ({len(rows)} rows)")


if __name__ == "__main__":
    main()
