//! The train/val/test split: whole styles are held out (docs/design.md §4: the test split
//! measures generalisation to unseen styles).

/// The style hold-out of split v1 (docs/design.md §4: the test split measures generalisation to
/// unseen styles).
pub const VAL_STYLES: [&str; 3] = ["dataset-2_youthful", "dataset-1_childish", "dataset-1_happy"];
/// Split v2's validation styles: v1's plus dataset-2 `exhausted`, so that validation holds a
/// low-posture style as the test does (docs/results/README.md, "What would unblock it").
pub const VAL_STYLES_V2: [&str; 4] =
    ["dataset-2_youthful", "dataset-2_exhausted", "dataset-1_childish", "dataset-1_happy"];
/// The test styles (the same in every split version).
pub const TEST_STYLES: [&str; 3] = ["dataset-2_elderly", "dataset-1_old", "dataset-1_tired"];

/// Which styles are held out for validation (docs/dataset.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SplitVersion {
    /// The shipped models' split: [`VAL_STYLES`].
    #[default]
    V1,
    /// Validation also holds dataset-2 `exhausted`, a low-posture style: [`VAL_STYLES_V2`].
    V2,
}

impl SplitVersion {
    /// The validation styles of this version.
    pub fn val_styles(self) -> &'static [&'static str] {
        match self {
            SplitVersion::V1 => &VAL_STYLES,
            SplitVersion::V2 => &VAL_STYLES_V2,
        }
    }

    /// The split (`train`, `val` or `test`) of a clip of `style`.
    ///
    /// ```
    /// use hmd2_data::SplitVersion;
    /// assert_eq!(SplitVersion::V1.split_of("dataset-2_elderly"), "test");
    /// assert_eq!(SplitVersion::V2.split_of("dataset-2_exhausted"), "val");
    /// ```
    pub fn split_of(self, style: &str) -> &'static str {
        if TEST_STYLES.contains(&style) {
            "test"
        } else if self.val_styles().contains(&style) {
            "val"
        } else {
            "train"
        }
    }

    /// The version's name in `split.json` (`v1`, `v2`).
    pub fn name(self) -> &'static str {
        match self {
            SplitVersion::V1 => "v1",
            SplitVersion::V2 => "v2",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn v2_moves_exhausted_to_validation_and_keeps_the_test() {
        assert_eq!(SplitVersion::V1.split_of("dataset-2_exhausted"), "train");
        assert_eq!(SplitVersion::V2.split_of("dataset-2_exhausted"), "val");
        for v in [SplitVersion::V1, SplitVersion::V2] {
            assert_eq!(v.split_of("dataset-2_youthful"), "val");
            assert_eq!(v.split_of("dataset-2_normal"), "train");
            for t in TEST_STYLES {
                assert_eq!(v.split_of(t), "test");
            }
        }
        assert_eq!((SplitVersion::V1.name(), SplitVersion::V2.name()), ("v1", "v2"));
    }
}
