//! pns-navigation-core
