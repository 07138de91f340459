//! knn (in progress).
