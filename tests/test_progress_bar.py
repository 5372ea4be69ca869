"""The CLI's one progress bar never goes back: a stage that restarts the count opens a new bar."""

from demosift.cli.progress import progress_bar


def test_a_stage_starting_below_the_count_opens_its_own_bar(capsys):
    with progress_bar("cleaning") as update:
        update(14000, 14000, "round 1/3: choosing the scoring network")
        update(1500, 9000, "round 1/3: training fold policies")
        update(3000, 9000, "round 2/3: training fold policies")
    err = capsys.readouterr().err
    assert "choosing the scoring network" in err and "14000/14000" in err
    assert "round 2/3: training fold policies" in err and "3000/9000" in err


def test_stages_that_carry_the_count_on_share_one_bar(capsys):
    with progress_bar("cleaning") as update:
        update(1000, 9000, "round 1/3: training fold policies")
        update(4000, 9000, "round 2/3: training fold policies")
    err = capsys.readouterr().err
    assert "4000/9000" in err
    assert "round 1/3" not in err  # the label followed the stage on the same bar
