C ======================================================================
C  umat_tow_fs.f -- Abaqus/Standard UMAT: the finite-strain,
C  transversely isotropic tow material of multiscale_tow (Python
C  reference: multiscale_tow.law.transverse; constants written by
C  multiscale_tow.law.export.vumat.write_umat_fs).
C
C  * Finite strain (NLGEOM=YES): the stress is a function of the
C    deformation gradient DFGRD1 alone (hyperelastic, no increment
C    integration). With *ORIENTATION the components of DFGRD1, STRESS
C    and DDSDDE are in the local system; the fibre is local
C    direction 1 in the reference configuration.
C  * STRESS (NTENS = 6: 11, 22, 33, 12, 13, 23) is the Cauchy stress.
C  * DDSDDE is the full, coupled tangent of the Jaumann rate of the
C    Kirchhoff stress over J: column (ij) is the derivative of
C    TAU / J along F + (h/2)(e_i e_j^T + e_j e_i^T) F (the
C    symmetric velocity gradient of a unit engineering strain rate,
C    no spin), taken by the complex step (exact to rounding). It is
C    symmetric.
C  * A dry tow carries no transverse tension: for Jt > 1 pc = 0 and
C    the transverse volumetric stiffness vanishes (DDSDDE is then
C    positive semi-definite only).
C  * STATEV (NSTATV up to 6): fibre stretch lf, Vf = Vf0 / Jt, Jt,
C    the unit fibre direction F a0 / |F a0| (3 components).
C  * SSE: the energy W per unit reference volume over J (per unit
C    current volume). SPD, SCD: 0 (elastic).
C  * Only 3D stress states (NDI = 3, NSHR = 3); J <= 0 stops (XIT).
C ======================================================================
      SUBROUTINE UMAT(STRESS,STATEV,DDSDDE,SSE,SPD,SCD,
     1 RPL,DDSDDT,DRPLDE,DRPLDT,
     2 STRAN,DSTRAN,TIME,DTIME,TEMP,DTEMP,PREDEF,DPRED,CMNAME,
     3 NDI,NSHR,NTENS,NSTATV,PROPS,NPROPS,COORDS,DROT,PNEWDT,
     4 CELENT,DFGRD0,DFGRD1,NOEL,NPT,LAYER,KSPT,JSTEP,KINC)
C
      INCLUDE 'ABA_PARAM.INC'
C
      CHARACTER*80 CMNAME
      DIMENSION STRESS(NTENS),STATEV(NSTATV),
     1 DDSDDE(NTENS,NTENS),DDSDDT(NTENS),DRPLDE(NTENS),
     2 STRAN(NTENS),DSTRAN(NTENS),TIME(2),PREDEF(1),DPRED(1),
     3 PROPS(NPROPS),COORDS(3),DROT(3,3),DFGRD0(3,3),DFGRD1(3,3),
     4 JSTEP(4)
      PARAMETER (NPMAX = 1004)
      DOUBLE PRECISION PR(NPMAX), FR(3,3), SG(3,3), DD(6,6), AN(3),
     1 WW, XJ, XLF, XJT, ST(6)
      INTEGER IU(6), JU(6)
      DATA IU /1, 2, 3, 1, 1, 2/
      DATA JU /1, 2, 3, 2, 3, 3/
C
      IF (NDI .NE. 3 .OR. NSHR .NE. 3) THEN
         WRITE(*,*) 'UMAT_TOW_FS: 3D stress states only, NDI = ', NDI,
     1        ', NSHR = ', NSHR
         CALL XIT
      END IF
      IERR = 1
      IF (NPROPS .LE. NPMAX) THEN
         DO I = 1, NPROPS
            PR(I) = PROPS(I)
         END DO
         CALL TFSCHK(PR, NPROPS, IERR)
      END IF
      IF (IERR .NE. 0) THEN
         WRITE(*,*) 'UMAT_TOW_FS: constants are not a tow material:',
     1        ' NPROPS = ', NPROPS
         CALL XIT
      END IF
      DO I = 1, 3
         DO J = 1, 3
            FR(I, J) = DFGRD1(I, J)
         END DO
      END DO
      CALL TFSSIG(PR, NPROPS, FR, SG, WW, XJ, XLF, XJT, AN)
      IF (.NOT. (XJ .GT. 0.0D0)) THEN
         WRITE(*,*) 'UMAT_TOW_FS: det F = ', XJ, ' at element ', NOEL
         CALL XIT
      END IF
      CALL TFSDDS(PR, NPROPS, FR, DD)
      DO I = 1, 6
         STRESS(I) = SG(IU(I), JU(I))
         DO J = 1, 6
            DDSDDE(I, J) = DD(I, J)
         END DO
      END DO
      SSE = WW / XJ
      SPD = 0.0D0
      SCD = 0.0D0
      ST(1) = XLF
      ST(2) = PR(3) / XJT
      ST(3) = XJT
      ST(4) = AN(1)
      ST(5) = AN(2)
      ST(6) = AN(3)
      DO I = 1, MIN(NSTATV, 6)
         STATEV(I) = ST(I)
      END DO
      RETURN
      END
C ======================================================================
C  Kernel of the finite-strain tow material (identical in
C  vumat_tow.f and umat_tow_fs.f; the Python reference is
C  multiscale_tow.law.transverse). Constants P(1..NP), NP = 4 + 5 K:
C    P(1) E1 axial modulus, P(2) GL longitudinal shear modulus,
C    P(3) Vf0, P(4) K (number of knots),
C    P(5 .. 4+K)       knots Jt_k, descending from 1,
C    P(5+K .. 4+2K)    pc at the knots (compaction pressure),
C    P(5+2K .. 4+3K)   dpc/dJt at the knots,
C    P(5+3K .. 4+4K)   mu at the knots (transverse shear modulus),
C    P(5+4K .. 4+5K)   dmu/dJt at the knots,
C    P(5+5K)           nu, the shear stiffening (optional: NP may
C                      be 5 + 5K; 0 where absent).
C  Energy per unit reference volume (fibre a0 = local direction 1):
C    W = E1/8 (I4-1)**2 + Wc(Jt) + mu(Jt) (x-1) + nu/2 (x-1)**2
C      + GL/2 (I5/I4**2-1)
C    Jt = J/sqrt(I4), x = (I1 I4 - I5)/(2 sqrt(I3 I4)), Wc' = -pc,
C    pc = 0 and mu = mu(1) exp(mu'(1) (Jt-1)/mu(1)) for Jt > 1
C    (mu = 0 where mu(1) = 0). Kirchhoff stress
C    TAU = 2 (W1 b + W3 I3 1 + W4 a(x)a + W5 (a(x)ba + ba(x)a)),
C    b = F F^T, a = F a0, Wk = dW/dIk. Complex arithmetic: the
C    tangent is the complex-step derivative (exact to rounding).
C ======================================================================
      SUBROUTINE TFSCHK(P, NP, IERR)
      IMPLICIT NONE
      INTEGER NP, IERR, K, J
      DOUBLE PRECISION P(NP)
      IERR = 1
      IF (NP .LT. 14) RETURN
      K = NINT(P(4))
      IF (K .LT. 2) RETURN
      IF (NP .NE. 4 + 5 * K .AND. NP .NE. 5 + 5 * K) RETURN
      IF (NP .EQ. 5 + 5 * K) THEN
         IF (.NOT. (P(NP) .GE. 0.0D0)) RETURN
      END IF
      IF (P(5) .NE. 1.0D0) RETURN
      DO J = 1, K - 1
         IF (P(5 + J) .GE. P(4 + J)) RETURN
      END DO
      IERR = 0
      RETURN
      END
C
C  TFSHRM: cubic Hermite through T(1..K) (descending), values Y,
C  slopes D at X: value V, derivative DV, integral AI from T(1) to X
C  (exact, interval by interval); the end cubics are continued.
      SUBROUTINE TFSHRM(K, T, Y, D, X, V, DV, AI)
      IMPLICIT NONE
      INTEGER K, J, L
      DOUBLE PRECISION T(K), Y(K), D(K), H, SL, TT, C0, C1
      COMPLEX*16 X, V, DV, AI, S
      L = 1
      DO J = 1, K - 1
         IF (DBLE(X) .LE. T(J)) L = J
      END DO
      AI = (0.0D0, 0.0D0)
      DO J = 1, L
         H = T(J + 1) - T(J)
         SL = (Y(J + 1) - Y(J)) / H
         TT = (D(J) + D(J + 1) - 2.0D0 * SL) / H
         C0 = TT / H
         C1 = (SL - D(J)) / H - TT
         IF (J .LT. L) THEN
            AI = AI + ((((C0 / 4.0D0) * H + C1 / 3.0D0) * H
     1           + D(J) / 2.0D0) * H + Y(J)) * H
         END IF
      END DO
      S = X - T(L)
      V = ((C0 * S + C1) * S + D(L)) * S + Y(L)
      DV = (3.0D0 * C0 * S + 2.0D0 * C1) * S + D(L)
      AI = AI + ((((C0 / 4.0D0) * S + C1 / 3.0D0) * S
     1     + D(L) / 2.0D0) * S + Y(L)) * S
      RETURN
      END
C
C  TFSTAU: Kirchhoff stress TAU and energy W at (complex) F
      SUBROUTINE TFSTAU(P, NP, F, TAU, W)
      IMPLICIT NONE
      INTEGER NP, K, I, J, M
      DOUBLE PRECISION P(NP), E1, GL, XNU
      COMPLEX*16 F(3,3), TAU(3,3), W, B(3,3), C(3,3), A(3), BA(3)
      COMPLEX*16 XI1, XI3, XI4, XI5, XJ, XJT, R, X, S
      COMPLEX*16 PC, DPC, WC, XMU, DMU, DUM, WJ, W1, W3, W4, W5
      E1 = P(1)
      GL = P(2)
      K = NINT(P(4))
      XNU = 0.0D0
      IF (NP .EQ. 5 + 5 * K) XNU = P(NP)
      DO I = 1, 3
         DO J = 1, 3
            C(I, J) = (0.0D0, 0.0D0)
            B(I, J) = (0.0D0, 0.0D0)
            DO M = 1, 3
               C(I, J) = C(I, J) + F(M, I) * F(M, J)
               B(I, J) = B(I, J) + F(I, M) * F(J, M)
            END DO
         END DO
      END DO
      XJ = F(1,1) * (F(2,2) * F(3,3) - F(2,3) * F(3,2))
     1   - F(1,2) * (F(2,1) * F(3,3) - F(2,3) * F(3,1))
     2   + F(1,3) * (F(2,1) * F(3,2) - F(2,2) * F(3,1))
      XI1 = C(1,1) + C(2,2) + C(3,3)
      XI3 = XJ**2
      XI4 = C(1,1)
      XI5 = C(1,1)**2 + C(2,1)**2 + C(3,1)**2
      DO I = 1, 3
         A(I) = F(I, 1)
      END DO
      DO I = 1, 3
         BA(I) = B(I,1) * A(1) + B(I,2) * A(2) + B(I,3) * A(3)
      END DO
      XJT = XJ / SQRT(XI4)
      R = SQRT(XI3 * XI4)
      X = (XI1 * XI4 - XI5) / (2.0D0 * R)
      S = XI5 / XI4**2 - 1.0D0
      IF (DBLE(XJT) .LE. 1.0D0) THEN
         CALL TFSHRM(K, P(5), P(5 + K), P(5 + 2 * K), XJT, PC, DPC, WC)
         WC = -WC
         CALL TFSHRM(K, P(5), P(5 + 3 * K), P(5 + 4 * K), XJT, XMU,
     1        DMU, DUM)
      ELSE
         PC = (0.0D0, 0.0D0)
         WC = (0.0D0, 0.0D0)
         XMU = P(5 + 3 * K)
         DMU = (0.0D0, 0.0D0)
         IF (DBLE(XMU) .GT. 0.0D0) THEN
C           tension: mu(1) exp(mu'(1) (Jt - 1) / mu(1)), C1 at Jt = 1
            XMU = P(5 + 3 * K) * EXP(P(5 + 4 * K) * (XJT - 1.0D0)
     1           / P(5 + 3 * K))
            DMU = P(5 + 4 * K) / P(5 + 3 * K) * XMU
         END IF
      END IF
      W = E1 / 8.0D0 * (XI4 - 1.0D0)**2 + WC + XMU * (X - 1.0D0)
     1  + XNU / 2.0D0 * (X - 1.0D0)**2 + GL / 2.0D0 * S
      WJ = -PC + DMU * (X - 1.0D0)
C     dW/dx: the shear modulus at this distortion
      XMU = XMU + XNU * (X - 1.0D0)
      W1 = XMU * XI4 / (2.0D0 * R)
      W3 = WJ * XJT / (2.0D0 * XI3) - XMU * X / (2.0D0 * XI3)
      W4 = E1 / 4.0D0 * (XI4 - 1.0D0) - WJ * XJT / (2.0D0 * XI4)
     1   + XMU * (XI1 / (2.0D0 * R) - X / (2.0D0 * XI4))
     2   - GL * XI5 / XI4**3
      W5 = -XMU / (2.0D0 * R) + GL / (2.0D0 * XI4**2)
      DO I = 1, 3
         DO J = 1, 3
            TAU(I, J) = 2.0D0 * (W1 * B(I, J) + W4 * A(I) * A(J)
     1           + W5 * (A(I) * BA(J) + BA(I) * A(J)))
         END DO
         TAU(I, I) = TAU(I, I) + 2.0D0 * W3 * XI3
      END DO
      RETURN
      END
C
C  TFSSIG: real F: Cauchy stress SIG(3,3), energy W (per unit
C  reference volume), J, and the state: fibre stretch XLF, Jt,
C  unit fibre direction AN = F a0 / |F a0|
      SUBROUTINE TFSSIG(P, NP, FR, SIG, W, XJ, XLF, XJT, AN)
      IMPLICIT NONE
      INTEGER NP, I, J
      DOUBLE PRECISION P(NP), FR(3,3), SIG(3,3), W, XJ, XLF, XJT
      DOUBLE PRECISION AN(3)
      COMPLEX*16 FC(3,3), TC(3,3), WC
      DO I = 1, 3
         DO J = 1, 3
            FC(I, J) = DCMPLX(FR(I, J), 0.0D0)
         END DO
      END DO
      CALL TFSTAU(P, NP, FC, TC, WC)
      XJ = FR(1,1) * (FR(2,2) * FR(3,3) - FR(2,3) * FR(3,2))
     1   - FR(1,2) * (FR(2,1) * FR(3,3) - FR(2,3) * FR(3,1))
     2   + FR(1,3) * (FR(2,1) * FR(3,2) - FR(2,2) * FR(3,1))
      DO I = 1, 3
         DO J = 1, 3
            SIG(I, J) = DBLE(TC(I, J)) / XJ
         END DO
      END DO
      W = DBLE(WC)
      XLF = SQRT(FR(1,1)**2 + FR(2,1)**2 + FR(3,1)**2)
      XJT = XJ / XLF
      DO I = 1, 3
         AN(I) = FR(I, 1) / XLF
      END DO
      RETURN
      END
C
C  TFSDDS: the Jaumann-rate tangent DDS(6,6) of the Cauchy stress in
C  Abaqus/Standard order 11, 22, 33, 12, 13, 23 (engineering shear):
C  column (ij) = dTAU/dh / J along F + (h/2)(e_i e_j^T + e_j e_i^T) F,
C  by the complex step h = i 1E-30 (no subtraction: exact to rounding)
      SUBROUTINE TFSDDS(P, NP, FR, DDS)
      IMPLICIT NONE
      INTEGER NP, I, J, M, N, IC, IR
      INTEGER IU(6), JU(6)
      DOUBLE PRECISION P(NP), FR(3,3), DDS(6,6), XJ, H, E(3,3)
      COMPLEX*16 FC(3,3), TC(3,3), WC
      DATA IU /1, 2, 3, 1, 1, 2/
      DATA JU /1, 2, 3, 2, 3, 3/
      H = 1.0D-30
      XJ = FR(1,1) * (FR(2,2) * FR(3,3) - FR(2,3) * FR(3,2))
     1   - FR(1,2) * (FR(2,1) * FR(3,3) - FR(2,3) * FR(3,1))
     2   + FR(1,3) * (FR(2,1) * FR(3,2) - FR(2,2) * FR(3,1))
      DO IC = 1, 6
         DO I = 1, 3
            DO J = 1, 3
               E(I, J) = 0.0D0
            END DO
         END DO
         E(IU(IC), JU(IC)) = E(IU(IC), JU(IC)) + 0.5D0
         E(JU(IC), IU(IC)) = E(JU(IC), IU(IC)) + 0.5D0
         DO I = 1, 3
            DO J = 1, 3
               FC(I, J) = DCMPLX(FR(I, J), 0.0D0)
               DO M = 1, 3
                  FC(I, J) = FC(I, J) + DCMPLX(0.0D0, H * E(I, M)
     1                 * FR(M, J))
               END DO
            END DO
         END DO
         CALL TFSTAU(P, NP, FC, TC, WC)
         DO IR = 1, 6
            M = IU(IR)
            N = JU(IR)
            DDS(IR, IC) = DIMAG(TC(M, N)) / H / XJ
         END DO
      END DO
      RETURN
      END
