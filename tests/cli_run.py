"""Running a command line's ``main`` inside a test, as a user's shell would see it."""


def run_main(main, argv, capsys):
    """``(exit code, stderr)`` of ``main(argv)`` (a ``SystemExit`` gives its code); a traceback
    on stderr fails the test: a user's input never meets one."""
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err
