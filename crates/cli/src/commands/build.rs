//! `topomap build`: a map from an image folder, batch (unordered collection) or `--online`
//! (a sequence, frame by frame, crash-safe).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use serde_json::{Value, json};
use topomap_map::build::{
    Extracted, Skipped, build_batch, extract_images, image_name, list_images,
};
use topomap_map::config::CONFIG_KEY;
use topomap_map::online::{FrameOutcome, OnlineBuilder};
use topomap_map::progress::Progress;
use topomap_map::{BuildConfig, MapStore, Pipeline, SqliteStore};
use topomap_postgres::PostgresStore;
use topomap_traits::{Error, ErrorKind, FeatureSet, HasErrorKind, Result};

use crate::camera_arg::parse_camera;
use crate::commands::common::{context, is_server, map_name, open_server};
use crate::output::{Ctx, check_folder_of, print_json};

/// Frames the online vocabulary is trained on (at most).
pub const ONLINE_TRAINING_FRAMES: usize = 32;

/// Options of `topomap build`.
#[derive(Debug, Args)]
pub struct BuildArgs {
    /// Folder of images (png, jpg, jpeg, pgm, ppm, pnm, tif, tiff), taken in file-name order; a
    /// node's name is its file name. Unreadable or empty images are skipped and listed.
    #[arg(long)]
    pub images: PathBuf,
    /// Camera SPEC of the images: `cylindrical:f=…[,cy=…][,u0=…]`,
    /// `pinhole:fx=…,fy=…,cx=…,cy=…[,k1=…,k2=…,k3=…,p1=…,p2=…]`, `equirect`, or a JSON file
    /// `{"model": "pinhole", "fx": …}` with the same fields.
    #[arg(long)]
    pub camera: String,
    /// The map: a file (SQLite), or a map on a PostgreSQL server
    /// (`postgresql://user@host/db?map=NAME`, created when missing). A batch build needs a new (or
    /// empty) map; `--online` creates one or continues an online map. A batch build is the map's
    /// only builder while it runs (another is refused as busy); online builds of different
    /// `--robot`s add to one server map at once.
    #[arg(long)]
    pub map: PathBuf,
    /// Geometric verifier; `auto` picks five-point for a pinhole camera and planar for panoramas
    /// [default: auto].
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(
        std::iter::once(topomap_map::config::AUTO_VERIFIER).chain(topomap_robust::VERIFIER_NAMES)))]
    pub verifier: Option<String>,
    /// Descriptor matcher [default: brute].
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(topomap_map::config::MATCHER_NAMES))]
    pub matcher: Option<String>,
    /// Image index for the shortlist [default: vocabtree].
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(topomap_map::config::INDEX_NAMES))]
    pub index: Option<String>,
    /// Similarity measure; `auto` picks a-contrario-spread for panoramas and inlier-ratio for a
    /// pinhole camera [default: auto].
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(
        std::iter::once(topomap_map::config::AUTO_SIMILARITY).chain(topomap_graph::similarity::SIMILARITY_NAMES)))]
    pub similarity: Option<String>,
    /// Shortlist length per image (0: all pairs in a batch build) [default: 12].
    #[arg(long)]
    pub candidates: Option<usize>,
    /// Batch builds with a shortlist: after the shortlist, verify up to N more pairs per image
    /// that close a triangle of the links found (neighbours of verified neighbours; 0: off)
    /// [default: 0].
    #[arg(long, value_name = "N")]
    pub transitive: Option<usize>,
    /// Lowe's ratio of the descriptor matching [default: 0.8].
    #[arg(long)]
    pub ratio: Option<f32>,
    /// Online (sequence) build, after the image-collections paper's: for each frame in name
    /// order the index shortlist is verified; a frame matches a node it sees at least half as
    /// well as the previous frame (a match only adds a link from the previous frame's node to the
    /// matched node, a loop closure), otherwise the frame becomes a new node linked to the
    /// previous one and to every node it verified with. One line per frame is printed as it is stored; every frame is one
    /// transaction, so a killed build keeps every frame reported. The vocabulary of a new map is
    /// trained on the first min(n, 32) frames. Frames whose name is already in the map are
    /// skipped (continuing a build). With `--json`, one line `{"frame": …}` per frame as it is
    /// stored, then the summary object as the last line.
    #[arg(long)]
    pub online: bool,
    /// With `--online`: a frame matches a map node only when their similarity is at least S
    /// (default: at least half the frame's similarity to the previous frame; 1e-9 gives the
    /// paper's rule, any verified link is a match, which keeps a sequence to about a node per
    /// room; a threshold such as 0.3 for inlier-ratio keeps more of it).
    #[arg(
        long,
        value_name = "S",
        requires = "online",
        allow_negative_numbers = true
    )]
    pub match_similarity: Option<f64>,
    /// With `--online`: the robot (camera, session) whose frames these are — the map's track
    /// for them. On a server map, online builds of different robots run at once: each follows
    /// the nodes the others add, matches and links to them (loop closures between robots), and
    /// continues its own sequence; a second build of the same robot is refused as busy. A build
    /// continued later goes on from its robot's last frame [default: none, one robot].
    #[arg(long, value_name = "NAME", requires = "online")]
    pub robot: Option<String>,
    /// Seed of every random choice (vocabulary, verification) [default: 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Never grow the map file beyond SIZE: bytes, or with a suffix k/K/KB (10³), KiB (2¹⁰),
    /// M/MB, MiB, G/GB, GiB. A write that would is refused as on a full disk: a batch build
    /// stores nothing (and removes the map file it made), an online build stops with an error
    /// and keeps every frame it reported. For quotas on shared disks.
    #[arg(long, value_name = "SIZE", value_parser = parse_size)]
    pub max_map_size: Option<u64>,
}

/// Parses a size in bytes with an optional decimal (k, M, G, with or without B) or binary (KiB,
/// MiB, GiB) suffix.
fn parse_size(arg: &str) -> std::result::Result<u64, String> {
    let t = arg.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, suffix) = t.split_at(split);
    let scale: f64 = match suffix.trim() {
        "" | "B" => 1.0,
        "k" | "K" | "kB" | "KB" => 1e3,
        "KiB" => 1024.0,
        "M" | "MB" => 1e6,
        "MiB" => 1024.0 * 1024.0,
        "G" | "GB" => 1e9,
        "GiB" => 1024.0 * 1024.0 * 1024.0,
        other => {
            return Err(format!(
                "unknown size unit `{other}` (use bytes, k, M, G, KiB, MiB or GiB)"
            ));
        }
    };
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{arg}` is not a size (e.g. 500M, 2GiB, 100000)"))?;
    let bytes = value * scale;
    if !(bytes.is_finite() && (1.0..1.8e19).contains(&bytes)) {
        return Err(format!("size `{arg}` is out of range (1 byte to 16 EiB)"));
    }
    Ok(bytes as u64)
}

/// The store a build writes: a map file (its exclusive writer) or a map on a PostgreSQL server
/// (holding the map's exclusive-writer lock).
enum Writer {
    File(SqliteStore),
    Server(Box<PostgresStore>),
}

impl Writer {
    fn store(&mut self) -> &mut dyn MapStore {
        match self {
            Writer::File(s) => s,
            Writer::Server(s) => &mut **s,
        }
    }

    /// Closes the store (a file is checkpointed into one file).
    fn close(self, map_name: &str) -> Result<()> {
        match self {
            Writer::File(s) => s
                .close()
                .map_err(|e| context(e, &format!("map {map_name}"), map_name)),
            Writer::Server(s) => {
                drop(s);
                Ok(())
            }
        }
    }
}

/// Applies `--max-map-size` to a map file this build writes (a server map: refused).
fn limit_size(store: &mut Writer, args: &BuildArgs, map_name: &str) -> Result<()> {
    let Some(max) = args.max_map_size else {
        return Ok(());
    };
    match store {
        Writer::File(s) => s
            .set_size_limit(max)
            .map(|_| ())
            .map_err(|e| context(e, &format!("map {map_name}"), map_name)),
        Writer::Server(_) => Err(Error::invalid(format!(
            "--max-map-size limits a map file; {map_name} is on a server (use the server's quotas)"
        ))
        .with_input(map_name.to_string())),
    }
}

impl BuildArgs {
    /// The build config of the flags (unset flags take [`BuildConfig::default`]'s values).
    pub fn config(&self, camera: String) -> BuildConfig {
        let d = BuildConfig::default();
        BuildConfig {
            camera,
            verifier: self.verifier.clone().unwrap_or(d.verifier),
            matcher: self.matcher.clone().unwrap_or(d.matcher),
            index: self.index.clone().unwrap_or(d.index),
            similarity: self.similarity.clone().unwrap_or(d.similarity),
            candidates: self.candidates.unwrap_or(d.candidates),
            transitive: self.transitive.unwrap_or(d.transitive),
            ratio: self.ratio.unwrap_or(d.ratio),
            seed: self.seed.unwrap_or(d.seed),
            online: self.online,
            match_similarity: self.match_similarity,
            ..d
        }
    }
}

/// Checks the `--map` path before any work: an existing path must be a file; a new one needs an
/// existing folder to be created in.
fn check_map_path(map: &Path) -> Result<()> {
    let name = map.display().to_string();
    let bad = |kind, msg: String| Err(Error::new(kind, msg).with_input(name.clone()));
    if map.is_dir() {
        return bad(
            ErrorKind::InvalidParameter,
            format!("map {name} is a directory, not a map file"),
        );
    }
    if !map.exists() {
        check_folder_of(&format!("map {name}"), map)?;
    }
    Ok(())
}

/// Removes a map file this run created and its SQLite sidecars (`-wal`, `-shm`).
fn remove_map_files(map: &Path) {
    for p in SqliteStore::files_of(map) {
        let _ = std::fs::remove_file(p);
    }
}

fn report_skipped(ctx: &Ctx, skipped: &[Skipped]) {
    for s in skipped {
        ctx.say(format!("skipped {}: {}", s.name, s.reason));
    }
}

/// Runs `topomap build`.
pub fn run(args: &BuildArgs, ctx: &Ctx) -> Result<Value> {
    let spec = parse_camera(&args.camera)?;
    let config = args.config(spec.to_string());
    let pipeline = config.pipeline()?;
    let paths =
        list_images(&args.images).map_err(|e| e.with_input(args.images.display().to_string()))?;
    if paths.is_empty() {
        return Err(Error::new(
            ErrorKind::NotFound,
            format!("no image files in {}", args.images.display()),
        ));
    }
    if is_server(&args.map) && args.max_map_size.is_some() {
        // Before anything is created on the server.
        let name = map_name(&args.map);
        return Err(Error::invalid(format!(
            "--max-map-size limits a map file; {name} is on a server (use the server's quotas)"
        ))
        .with_input(name));
    }
    let progress = Progress::new(ctx.quiet);
    if args.online {
        run_online(args, ctx, &config, &pipeline, &paths, &progress)
    } else {
        run_batch(args, ctx, &config, &pipeline, &paths, &progress)
    }
}

fn run_batch(
    args: &BuildArgs,
    ctx: &Ctx,
    config: &BuildConfig,
    pipeline: &Pipeline,
    paths: &[PathBuf],
    progress: &Progress,
) -> Result<Value> {
    let map_name = map_name(&args.map);
    let t = Instant::now();
    // Refuse a map that already holds images, is written by another build, or cannot be created,
    // before any work (and before creating a file).
    let mut server = None;
    if is_server(&args.map) {
        let (store, created) = open_server(&args.map, &map_name, None)?;
        let n = store.image_count()?;
        if n > 0 {
            return Err(Error::new(
                ErrorKind::InvalidParameter,
                format!(
                    "map {map_name} already holds {n} images; a batch build needs a new map \
                     (use --online to add images to an online map)"
                ),
            )
            .with_input(map_name.clone()));
        }
        server = Some((store, created));
    } else {
        check_map_path(&args.map)?;
    }
    if server.is_none() && args.map.exists() {
        let store = SqliteStore::open_read_only(&args.map)
            .map_err(|e| context(e, &format!("map {map_name}"), &map_name))?;
        let n = store.image_count()?;
        if n > 0 {
            return Err(Error::new(
                ErrorKind::InvalidParameter,
                format!(
                    "map {map_name} already holds {n} images; a batch build needs a new map file \
                     (use --online to add images to an online map)"
                ),
            )
            .with_input(map_name.clone()));
        }
        if let Some(writer) = SqliteStore::writer_of(&args.map) {
            return Err(Error::new(
                ErrorKind::Busy,
                format!("map {map_name}: in use by another writer, {writer}"),
            )
            .with_input(map_name.clone()));
        }
    }
    let (extracted, mut skipped) = extract_images(paths, &config.camera, pipeline, progress);
    report_skipped(ctx, &skipped);
    if extracted.len() < 2 {
        if let Some((s, true)) = server {
            // The map this run created holds nothing: do not leave it behind.
            drop(s);
            let _ = PostgresStore::drop_map(args.map.to_str().unwrap_or_default());
        }
        return Err(Error::new(
            ErrorKind::TooFewSamples,
            format!(
                "{} readable image(s) in {} ({} skipped); a batch map needs at least 2",
                extracted.len(),
                args.images.display(),
                skipped.len()
            ),
        )
        .with_input(args.images.display().to_string()));
    }
    // Whether this run made the file (and may remove it on failure): only when its own
    // `create` succeeded, never when another run made it first.
    let (mut store, created) = match server {
        Some((s, created)) => (Writer::Server(Box::new(s)), created),
        None => match SqliteStore::create(&args.map) {
            Ok(store) => (Writer::File(store), true),
            Err(e) if e.kind() == ErrorKind::InvalidParameter && args.map.is_file() => (
                Writer::File(
                    SqliteStore::open(&args.map)
                        .map_err(|e| context(e, &format!("map {map_name}"), &map_name))?,
                ),
                false,
            ),
            Err(e) => return Err(context(e, &format!("map {map_name}"), &map_name)),
        },
    };
    let built = limit_size(&mut store, args, &map_name).and_then(|()| {
        build_batch(store.store(), extracted, config, progress)
            .map_err(|e| context(e, &format!("map {map_name}"), &map_name))
    });
    let built = match built {
        Ok(b) => b,
        Err(e) => {
            if created {
                // The map is this build's and holds no finished map (the batch is one
                // transaction): do not leave it behind (removed while this build still holds
                // the writer lock).
                match store {
                    Writer::File(s) => {
                        remove_map_files(&args.map);
                        drop(s);
                    }
                    Writer::Server(s) => {
                        drop(s);
                        let _ = PostgresStore::drop_map(args.map.to_str().unwrap_or_default());
                    }
                }
            }
            return Err(e);
        }
    };
    store.close(&map_name)?;
    let (mut summary, _graph) = built;
    skipped.append(&mut summary.skipped);
    let seconds = t.elapsed().as_secs_f64();
    ctx.say(format!(
        "built {map_name}: {} images, {} edges, {} pairs verified, {} skipped, {seconds:.1} s",
        summary.images,
        summary.edges,
        summary.pairs_verified,
        skipped.len()
    ));
    Ok(json!({
        "images": summary.images,
        "edges": summary.edges,
        "pairs_verified": summary.pairs_verified,
        "seconds": seconds,
        "skipped": skipped,
        "map": map_name,
        "online": false,
    }))
}

fn run_online(
    args: &BuildArgs,
    ctx: &Ctx,
    config: &BuildConfig,
    pipeline: &Pipeline,
    paths: &[PathBuf],
    progress: &Progress,
) -> Result<Value> {
    let map_name = map_name(&args.map);
    let t = Instant::now();
    let mut writer = if is_server(&args.map) {
        let track = args.robot.as_deref().unwrap_or("");
        Writer::Server(Box::new(open_server(&args.map, &map_name, Some(track))?.0))
    } else {
        check_map_path(&args.map)?;
        Writer::File(
            SqliteStore::open_or_create(&args.map)
                .map_err(|e| context(e, &format!("map {map_name}"), &map_name))?,
        )
    };
    limit_size(&mut writer, args, &map_name)?;
    let store = writer.store();
    // Continuing: only an online map, with its stored config; frames already in it are skipped.
    if let Some(text) = store.meta(CONFIG_KEY)? {
        let stored = BuildConfig::from_json(&text)
            .map_err(|e| context(e, &format!("map {map_name}"), &map_name))?;
        if !stored.online {
            return Err(Error::new(
                ErrorKind::InvalidParameter,
                format!(
                    "map {map_name} was built in batch; --online adds images only to a map built online (use a new map file)"
                ),
            ));
        }
        ctx.say(format!(
            "continuing online map {map_name} ({} images) with its stored config",
            store.image_count()?
        ));
    }
    // Frames already processed: recorded frames (added or matched), and the images of maps
    // recorded before frames were (schema < 3).
    let mut known: std::collections::HashSet<String> =
        store.images()?.into_iter().map(|i| i.name).collect();
    known.extend(store.frames()?.into_iter().map(|f| f.name));
    let mut skipped = Vec::new();
    let mut todo = Vec::with_capacity(paths.len());
    for p in paths {
        let name = image_name(p);
        if known.contains(&name) {
            skipped.push(Skipped {
                name,
                reason: "already in the map".into(),
            });
        } else {
            todo.push(p.clone());
        }
    }
    report_skipped(ctx, &skipped);
    let quiet = Progress::new(true);
    let n_train = todo.len().min(ONLINE_TRAINING_FRAMES);
    let (first, mut first_skipped) =
        extract_images(&todo[..n_train], &config.camera, pipeline, progress);
    report_skipped(ctx, &first_skipped);
    skipped.append(&mut first_skipped);
    let training: Vec<&FeatureSet> = first.iter().map(|e| &e.features).collect();
    let track = args.robot.as_deref().unwrap_or("");
    let mut builder = OnlineBuilder::with_track(store, config, &training, track)
        .map_err(|e| context(e, &format!("map {map_name}"), &map_name))?;
    let mut frames = Vec::new();
    for frame in &first {
        push_frame(&mut builder, frame, ctx, &mut frames)?;
    }
    // The rest in small chunks: extraction in parallel, frames in order.
    let chunk = rayon::current_num_threads().max(1) * 2;
    for part in todo[n_train..].chunks(chunk) {
        let (extracted, mut sk) = extract_images(part, &config.camera, pipeline, &quiet);
        report_skipped(ctx, &sk);
        skipped.append(&mut sk);
        for frame in &extracted {
            push_frame(&mut builder, frame, ctx, &mut frames)?;
        }
    }
    let pairs_verified = builder.pairs_verified();
    let (followed, conflicts) = (builder.followed(), builder.conflicts());
    drop(builder);
    let images = store.image_count()?;
    let edges = store.edges()?.len();
    let seconds = t.elapsed().as_secs_f64();
    let others = if followed > 0 {
        format!(", {followed} nodes from other robots")
    } else {
        String::new()
    };
    ctx.say(format!(
        "built {map_name} online: {images} images, {edges} edges, {pairs_verified} pairs verified{others}, {} skipped, {seconds:.1} s",
        skipped.len()
    ));
    Ok(json!({
        "images": images,
        "edges": edges,
        "pairs_verified": pairs_verified,
        "seconds": seconds,
        "skipped": skipped,
        "map": map_name,
        "online": true,
        "robot": args.robot,
        "followed": followed,
        "conflicts": conflicts,
        "frames": frames,
    }))
}

fn push_frame(
    builder: &mut OnlineBuilder<'_>,
    frame: &Extracted,
    ctx: &Ctx,
    frames: &mut Vec<Value>,
) -> Result<()> {
    let outcome = builder
        .push(frame)
        .map_err(|e| Error::new(e.kind(), format!("frame {}: {}", frame.name, e.message())))?;
    match outcome {
        FrameOutcome::Added {
            id,
            linked_to,
            also_linked_to,
        } => {
            let also = if also_linked_to.is_empty() {
                String::new()
            } else {
                let list: Vec<String> = also_linked_to.iter().map(|n| n.to_string()).collect();
                format!(", also to {}", list.join(", "))
            };
            ctx.say(match linked_to {
                Some(p) => format!("added {} as node {id} (linked to {p}{also})", frame.name),
                None if also.is_empty() => format!("added {} as node {id}", frame.name),
                None => format!("added {} as node {id} (linked{also})", frame.name),
            });
            frames.push(json!({"name": frame.name, "outcome": "added", "node": id,
                "linked": linked_to, "also_linked": also_linked_to}));
        }
        FrameOutcome::Matched {
            node,
            similarity,
            linked_from,
        } => {
            ctx.say(match linked_from {
                Some(p) => format!(
                    "matched {} to node {node} (S = {similarity:.3}, linked from {p})",
                    frame.name
                ),
                None => format!(
                    "matched {} to node {node} (S = {similarity:.3})",
                    frame.name
                ),
            });
            frames.push(
                json!({"name": frame.name, "outcome": "matched", "node": node,
                "similarity": similarity, "linked": linked_from}),
            );
        }
    }
    if ctx.json {
        // One line per frame as it is stored, so that a killed run leaves a record; the summary
        // object is the last line.
        if let Some(last) = frames.last() {
            print_json(&json!({ "frame": last }));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_size;

    #[test]
    fn sizes_parse_with_decimal_and_binary_units() {
        for (text, bytes) in [
            ("100000", 100_000),
            ("64K", 64_000),
            ("64KB", 64_000),
            ("64KiB", 65_536),
            ("1.5M", 1_500_000),
            ("2MiB", 2 << 20),
            ("3G", 3_000_000_000),
            ("1GiB", 1 << 30),
            (" 7 B", 7),
        ] {
            assert_eq!(parse_size(text), Ok(bytes), "{text}");
        }
        for bad in ["", "M", "12 parsecs", "-5", "0", "0.1", "1e30G", "1.2.3K"] {
            assert!(parse_size(bad).is_err(), "{bad:?} parsed");
        }
    }
}
