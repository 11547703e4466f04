//! Every subcommand has help text with its flags; `--version` works.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::topomap;

#[test]
fn every_subcommand_documents_its_flags() {
    for (cmd, flags) in [
        ("demo", &["--out", "--seed", "--quiet", "--json"][..]),
        (
            "build",
            &[
                "--images",
                "--camera",
                "--map",
                "--verifier",
                "--matcher",
                "--index",
                "--similarity",
                "--candidates",
                "--online",
                "--seed",
                "--threads",
                "min(n, 32)",
            ][..],
        ),
        ("reduce", &["--map", "--reducer"][..]),
        ("cluster", &["--map", "-k", "--auto"][..]),
        ("localize", &["--map", "--image", "--reduced"][..]),
        ("plan", &["--map", "--from", "--to", "--planner"][..]),
        (
            "relpose",
            &["--camera", "--verifier", "<IMAGE_A>", "<IMAGE_B>"][..],
        ),
        ("edges", &["--map"][..]),
        ("evaluate", &["--map", "--truth"][..]),
        ("export", &["--map", "--svg", "--truth"][..]),
    ] {
        let out = topomap(&[cmd, "--help"]);
        assert!(out.status.success(), "{cmd} --help");
        let text = String::from_utf8(out.stdout).unwrap();
        for f in flags {
            assert!(text.contains(f), "{cmd} --help lacks {f}:\n{text}");
        }
    }
    let out = topomap(&["--version"]);
    assert!(out.status.success());
    assert!(
        String::from_utf8(out.stdout)
            .unwrap()
            .starts_with("topomap ")
    );
    let out = topomap(&["no-such-command"]);
    assert_eq!(out.status.code(), Some(2));
}
