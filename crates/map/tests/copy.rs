//! `copy::copy_map` and `copy::compare` between SQLite stores (the server direction is tested in
//! the CLI's server tests): a copy equals its original, and compare sees every kind of change.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use topomap_conformance::map_store::write_images;
use topomap_map::SqliteStore;
use topomap_map::copy::{compare, copy_map};
use topomap_map::store::MapStore;
use topomap_traits::{ErrorKind, HasErrorKind};

fn original() -> SqliteStore {
    let mut a = SqliteStore::in_memory().unwrap();
    write_images(&mut a, 0, 0, 6, None, |_, _| ()).unwrap();
    a.set_places("clusters", &[(0, 0), (1, 0), (5, 1)]).unwrap();
    a.set_reduction("cds", &[1, 4]).unwrap();
    a.put_blob("index", &[1, 2, 3]).unwrap();
    a.set_meta("build_config", "{}").unwrap();
    a
}

#[test]
fn a_copy_equals_its_original_and_compare_sees_every_change() {
    let a = original();
    let mut b = SqliteStore::in_memory().unwrap();
    let summary = copy_map(&a, &mut b).unwrap();
    assert_eq!(
        (summary.images, summary.edges, summary.frames, summary.named),
        (6, 5, 0, 4)
    );
    compare(&a, &b).unwrap();
    // A copy never goes into a map that holds something.
    assert_eq!(
        copy_map(&a, &mut b).unwrap_err().kind(),
        ErrorKind::InvalidParameter
    );
    type Change = Box<dyn Fn(&mut SqliteStore)>;
    let changes: Vec<(&str, Change)> = vec![
        (
            "edges",
            Box::new(|s| {
                let mut e = s.edges().unwrap()[2].clone();
                e.similarity += 1e-12;
                s.put_edges(&[e]).unwrap();
            }),
        ),
        (
            "Places",
            Box::new(|s| s.set_places("clusters", &[(0, 1)]).unwrap()),
        ),
        (
            "Reductions",
            Box::new(|s| s.set_reduction("other", &[2]).unwrap()),
        ),
        (
            "Blobs",
            Box::new(|s| s.put_blob("index", &[1, 2, 4]).unwrap()),
        ),
        (
            "Meta",
            Box::new(|s| s.set_meta("build_config", "{ }").unwrap()),
        ),
    ];
    for (what, change) in changes {
        let mut c = SqliteStore::in_memory().unwrap();
        copy_map(&a, &mut c).unwrap();
        change(&mut c);
        let e = compare(&a, &c).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::CorruptData, "{what}: {e}");
        assert!(e.message().contains(what), "{what}: {e}");
    }
}
