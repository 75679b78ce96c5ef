

def test_the_sample_weather_scenario_is_understood(capsys):
    """routes/wsc_weather.toml with its sample file (routes/make_weather_samples.py):
    `planner check` reads the file, places its 11 towns on the route and accepts the start."""
    from planner.route import load_builtin_route

    assert main(["check", str(Path(__file__).resolve().parents[1] / "routes" / "wsc_weather.toml")]) == 0
    assert "solar: weather file" in capsys.readouterr().out
    weather = read_weather(Path(__file__).resolve().parents[1] / "routes" / "weather" / "wsc_weather.csv")
    weather.on_route(load_builtin_route("wsc_stuart_highway"))
    assert weather.latitude_deg.size == 11 and float(np.max(weather.offset_m)) < 5_000.0
