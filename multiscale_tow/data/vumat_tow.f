C ======================================================================
C  vumat_tow.f -- Abaqus/Explicit VUMAT: the finite-strain,
C  transversely isotropic tow material of multiscale_tow (Python
C  reference: multiscale_tow.law.transverse; constants written by
C  multiscale_tow.law.export.vumat.write_vumat).
C
C  * Hyperelastic in the corotational frame: with the stretch U
C    (stretchNew: 11, 22, 33, 12, 23, 31) the corotational Cauchy
C    stress is R^T sigma R = TAU(U) / J, F = R U; stressNew is that
C    stress (11, 22, 33, 12, 23, 31). With *ORIENTATION the frame is
C    the local one and the fibre is local direction 1 in the reference
C    configuration; in the corotational frame it is a = U a0 / |U a0|.
C  * stateNew (nstatev up to 6): fibre stretch lf = |U a0|,
C    Vf = Vf0 / Jt, Jt = J / lf, the fibre direction a (3 components,
C    corotational frame: the global one is R a = F a0 / |F a0|).
C  * enerInternNew: W / (density J), the energy per unit mass
C    (density: the current density of the call, rho0 = J rho).
C  * The packaging call (totalTime = 0 and stepTime = 0, fictitious
C    strains) returns the linear elastic response of the initial
C    moduli, stressOld + C0 : strainInc (tensor shear strains), C0
C    the tangent at F = I (compaction side: pc'(1) = -p'(0)).
C  * Only 3D (ndir = 3, nshr = 3). Single or double precision: the
C    constants and stretches are copied to REAL*8 for the kernel.
C  * A dry tow carries no transverse tension: for Jt > 1 pc = 0.
C ======================================================================
      subroutine vumat(
     1  nblock, ndir, nshr, nstatev, nfieldv, nprops, lanneal,
     2  stepTime, totalTime, dt, cmname, coordMp, charLength,
     3  props, density, strainInc, relSpinInc,
     4  tempOld, stretchOld, defgradOld, fieldOld,
     5  stressOld, stateOld, enerInternOld, enerInelasOld,
     6  tempNew, stretchNew, defgradNew, fieldNew,
     7  stressNew, stateNew, enerInternNew, enerInelasNew)
C
      include 'vaba_param.inc'
C
      dimension props(nprops), density(nblock), coordMp(nblock,*),
     1  charLength(nblock), strainInc(nblock,ndir+nshr),
     2  relSpinInc(nblock,nshr), tempOld(nblock),
     3  stretchOld(nblock,ndir+nshr),
     4  defgradOld(nblock,ndir+nshr+nshr),
     5  fieldOld(nblock,nfieldv), stressOld(nblock,ndir+nshr),
     6  stateOld(nblock,nstatev), enerInternOld(nblock),
     7  enerInelasOld(nblock), tempNew(nblock),
     8  stretchNew(nblock,ndir+nshr),
     9  defgradNew(nblock,ndir+nshr+nshr),
     1  fieldNew(nblock,nfieldv),
     2  stressNew(nblock,ndir+nshr), stateNew(nblock,nstatev),
     3  enerInternNew(nblock), enerInelasNew(nblock)
      character*80 cmname
C
      parameter (npmax = 1004)
      double precision pr(npmax), ur(3,3), sg(3,3), c0(6,6), an(3),
     1  ww, xj, xlf, xjt, st(6), eye(3,3), fac
      integer iv(6), jv(6), mapu(6)
C     VUMAT order 11, 22, 33, 12, 23, 31; the kernel's tangent is in
C     UMAT order 11, 22, 33, 12, 13, 23: VUMAT component k is UMAT
C     component mapu(k)
      data iv /1, 2, 3, 1, 2, 3/
      data jv /1, 2, 3, 2, 3, 1/
      data mapu /1, 2, 3, 4, 6, 5/
C
      if (ndir .ne. 3 .or. nshr .ne. 3) then
         write(*,*) 'VUMAT_TOW: 3D only, ndir = ', ndir,
     1        ', nshr = ', nshr
         call xplb_exit
      end if
      ierr = 1
      if (nprops .le. npmax) then
         do i = 1, nprops
            pr(i) = props(i)
         end do
         call tfschk(pr, nprops, ierr)
      end if
      if (ierr .ne. 0) then
         write(*,*) 'VUMAT_TOW: constants are not a tow material:',
     1        ' nprops = ', nprops
         call xplb_exit
      end if
C
      if (totalTime .eq. 0.0d0 .and. stepTime .eq. 0.0d0) then
C        packaging call: linear elastic with the initial moduli
         do i = 1, 3
            do j = 1, 3
               eye(i, j) = 0.0d0
            end do
            eye(i, i) = 1.0d0
         end do
         call tfsdds(pr, nprops, eye, c0)
         do km = 1, nblock
            do k = 1, 6
               stressNew(km, k) = stressOld(km, k)
               do l = 1, 6
                  fac = 1.0d0
                  if (l .gt. 3) fac = 2.0d0
                  stressNew(km, k) = stressNew(km, k)
     1              + c0(mapu(k), mapu(l)) * fac * strainInc(km, l)
               end do
            end do
            st(1) = 1.0d0
            st(2) = pr(3)
            st(3) = 1.0d0
            st(4) = 1.0d0
            st(5) = 0.0d0
            st(6) = 0.0d0
            do i = 1, min(nstatev, 6)
               stateNew(km, i) = st(i)
            end do
            enerInternNew(km) = enerInternOld(km)
            enerInelasNew(km) = enerInelasOld(km)
         end do
         return
      end if
C
      do km = 1, nblock
         do k = 1, 6
            ur(iv(k), jv(k)) = stretchNew(km, k)
            ur(jv(k), iv(k)) = stretchNew(km, k)
         end do
         call tfssig(pr, nprops, ur, sg, ww, xj, xlf, xjt, an)
         do k = 1, 6
            stressNew(km, k) = sg(iv(k), jv(k))
         end do
         st(1) = xlf
         st(2) = pr(3) / xjt
         st(3) = xjt
         st(4) = an(1)
         st(5) = an(2)
         st(6) = an(3)
         do i = 1, min(nstatev, 6)
            stateNew(km, i) = st(i)
         end do
         enerInternNew(km) = ww / (density(km) * xj)
         enerInelasNew(km) = enerInelasOld(km)
      end do
      return
      end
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
