import json

from superb_kinematics import model_report, predict


def test_model_report_json_keys(capsys):
    assert model_report.main(["--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert set(rep["eq1"]) >= {"parallelogram", "counter_parallelogram"}
    assert rep["cim_rotation_inertia"]["min"] <= rep["cim_rotation_inertia"]["max"]
    assert set(rep["reduced_inertia_at_actuator"]) >= {"dof1", "dof2"}
    assert abs(rep["moving_mass_ratio"] - 9.9) < 0.01
    assert [p["theta_deg"] for p in rep["poses"]] == [[45, 135], [30, 135], [45, 150]]
    assert all(len(p["q_deg"]) == 2 and len(p["xy_m"]) == 2 for p in rep["poses"])
    assert rep["workspace"]["x_m"][0] < rep["workspace"]["x_m"][1]


def test_model_report_text_and_ds4(capsys):
    assert model_report.main(["--params", "ds4"]) == 0
    assert "params=ds4" in capsys.readouterr().out
    assert model_report.main(["--params", "/no/such.yaml"]) != 0


def test_predict_json(capsys):
    argv = ["--dof", "2", "--from-theta", "45", "150", "--to-theta", "45", "120",
            "--peak-tip-accel", "1.6", "--json", "--rate", "2000"]
    assert predict.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("duration_s", "peak_tip_accel_g", "peak_torque_nm", "max_reduced_inertia",
                "force_reduction", "moment_reduction"):
        assert key in out
    assert out["balanced"]["max_force_n"] < out["unbalanced"]["max_force_n"]
    assert 0.9 < out["moment_reduction"] < 1.0


def test_predict_refuses_out_of_workspace(capsys):
    argv = ["--dof", "1", "--from-theta", "30", "135", "--to-theta", "80", "135",
            "--peak-tip-accel", "2"]
    assert predict.main(argv) != 0
    assert "workspace" in capsys.readouterr().err
