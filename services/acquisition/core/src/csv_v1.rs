//! CSV v1 recordings (see ../shared/DESIGN.md §5).
