//! The CPU rasterizer against gsplat's reference renders and autograd
//! gradients (`tests/fixtures/splat/splat_case*.json`): images to 1e-4
//! absolute, every gradient group to 1e-3 relative L2, pose included. Also
//! every file in `$GSGTRACK_ORACLE_DIR/splat/` when that variable is set.

use gsgtrack_lie::testing::extra_oracle_files;
use gsgtrack_splat::CpuRenderer;

use crate::splat_common as common;

fn check(text: &str, origin: &str) -> Result<String, String> {
    common::check_oracle(&mut CpuRenderer::new(), text, origin)
}

#[test]
fn fixtures_match_gsplat() {
    let cases = common::FIXTURES;
    let mut failures = Vec::new();
    for (name, text) in cases {
        match check(text, name) {
            Ok(r) => eprintln!("{name}: {r}"),
            Err(e) => failures.push(e),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn oracle_dir_cases_match_gsplat() {
    let files = extra_oracle_files("splat").unwrap_or_else(|e| panic!("{e}"));
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let r = check(&text, &f.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
        eprintln!("{}: {r}", f.display());
    }
}
