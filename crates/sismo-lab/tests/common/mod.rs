//! A quick design of the default twin, shared by the tests.
// Each test binary uses the part it needs.
#![allow(dead_code)]

use sismo_core::plant::RigParams;
use sismo_lab::design::Design;
use sismo_lab::procedure::{DesignSettings, design};
use sismo_lab::table::TwinTable;

/// The default twin as a table.
pub fn default_table() -> TwinTable {
    TwinTable {
        params: RigParams::default(),
        description: "embedded default".into(),
    }
}

/// Design settings with a 40 s identification.
pub fn quick_settings() -> DesignSettings {
    DesignSettings {
        ident_duration_s: 40.0,
        ..DesignSettings::default()
    }
}

/// The default twin, designed with a 40 s identification.
pub fn quick_design() -> (RigParams, Design) {
    let mut table = default_table();
    let d = design(&mut table, &quick_settings(), &mut |_| {})
        .unwrap()
        .design;
    (table.params, d)
}

/// The methods of `Table` other than `play`, forwarded to the field `$f` (a name or
/// a tuple index): a test table then writes only how it plays.
#[allow(unused_macros)]
macro_rules! forward_table {
    ($f:tt) => {
        fn fs(&self) -> f64 {
            self.$f.fs()
        }
        fn limits(&self) -> sismo_core::plant::LimitParams {
            self.$f.limits()
        }
        fn source(&self) -> sismo_lab::design::RigSource {
            self.$f.source()
        }
        fn twin_params(&self) -> Option<&sismo_core::plant::RigParams> {
            self.$f.twin_params()
        }
        fn piston_area_m2(&self) -> f64 {
            self.$f.piston_area_m2()
        }
        fn sensing_path(&self) -> sismo_core::sensing::SensingPath {
            self.$f.sensing_path()
        }
        // A test table plays its own way: never replaced by a clone of its twin.
        fn offline_twin(&self) -> Option<sismo_lab::table::TwinTable> {
            None
        }
    };
}
